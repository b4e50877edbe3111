//! The online configuration, parsed from the table's metadata (Config.to_dict() of the Python side).
