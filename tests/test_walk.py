"""The walk point location (crates/mca_core/src/walk.rs) of tables with a trend parameter:
their neighbour lists, the regions the walk finds against the tree's, the cue it gives, and
the readers' checks of the lists."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fidelity_helpers import fast_config, fast_trend_config
from mca_server import _core
from mca_server.drives import scenarios
from mca_server.errors import BuildError, TableError
from mca_server.fidelity import baselines
from mca_server.offline.table_builder import cached_table_path
from mca_server.offline.verify_walk import holds, jumpy_sequence, verify_walk
from mca_server.online.cue import cue
from mca_server.table import Table
from mca_server.table import file_format as table_io
from mca_server.table.axis import AxisTable

WALK_AXES = ("surge", "sway")


@pytest.fixture(scope="module")
def trend_path():  # type: ignore[no-untyped-def]
    return cached_table_path(fast_trend_config())


def _lane_change() -> np.ndarray:
    d = scenarios.drive("double_lane_change")
    d = d[(d[:, 0] >= 2.0) & (d[:, 0] <= 8.0)].copy()
    d[:, 0] -= d[0, 0]
    return d


def test_a_trend_table_has_neighbour_lists_and_a_plain_one_has_none(trend_path) -> None:
    header, _, axes = table_io.read(trend_path)
    assert header.format_minor == table_io.FORMAT_MINOR == 2
    by_name = {a.name: a for a in axes}
    for name in WALK_AXES:
        a = by_name[name]
        assert a.n_theta == 6
        assert a.neighbour_offsets.shape[0] == a.facets.shape[0] + 1
        assert a.neighbours.shape[0] > 0
    assert by_name["heave"].neighbour_offsets.shape[0] == 0  # no trend there
    plain_header, _, plain = table_io.read(cached_table_path(fast_config()))
    assert plain_header.format_minor == table_io.BASE_MINOR == 1
    assert all(a.neighbour_offsets.shape[0] == 0 for a in plain)


@pytest.mark.parametrize("name", WALK_AXES)
def test_the_walk_finds_a_region_of_theta_wherever_the_tree_does(trend_path, name: str) -> None:
    cfg = fast_trend_config()
    table = Table.load(trend_path)
    axis = table.axis(name)
    core = _core.Table(str(trend_path))
    veh = _lane_change()
    sim = cue(cfg, veh, algorithm="mpc")
    drive = baselines.thetas_of_run(cfg, veh, sim, name)
    for thetas in (drive, jumpy_sequence(axis, 3000, seed=7)):
        thetas = np.ascontiguousarray(thetas)
        u_walk, r_walk, in_walk, _ = core.walk_many(name, thetas)
        u_tree, _, in_tree, _ = core.evaluate_many(name, thetas)
        assert np.array_equal(in_walk, in_tree)
        assert in_walk.sum() > 0.5 * len(thetas)
        for k in np.flatnonzero(in_walk):
            assert holds(axis, int(r_walk[k]), thetas[k]), k
        # where both find θ inside, regions may differ only on a shared boundary, where the
        # law is continuous
        scale = 1.0 + np.abs(u_tree[in_tree]).max()
        assert np.abs(u_walk[in_walk] - u_tree[in_tree]).max() <= 1e-7 * scale
        assert np.all(np.isfinite(u_walk))


def test_the_walk_tests_fewer_facets_than_the_tree_along_a_drive(trend_path) -> None:
    cfg = fast_trend_config()
    core = _core.Table(str(trend_path))
    veh = _lane_change()
    sim = cue(cfg, veh, algorithm="mpc")
    for name in WALK_AXES:
        thetas = np.ascontiguousarray(baselines.thetas_of_run(cfg, veh, sim, name))
        walk_tests = core.walk_many(name, thetas)[3].astype(np.int64)
        tree_tests = core.evaluate_many(name, thetas)[3].astype(np.int64)
        # exact counts of hyperplane tests (no timing): the walk tests one region per tick
        # where the last one still holds θ
        assert walk_tests.mean() < tree_tests.mean(), name


def test_the_cue_with_the_walk_is_the_cue_of_the_tree(trend_path, tmp_path) -> None:
    cfg = fast_trend_config()
    header, config_dict, axes = table_io.read(trend_path)
    no_lists = [
        dataclasses.replace(
            a,
            neighbour_offsets=np.zeros(0, dtype=np.uint32),
            neighbours=np.zeros(0, dtype=np.uint32),
        )
        for a in axes
    ]
    tree_only = tmp_path / "tree_only.mcat"
    tree_only.write_bytes(table_io.encode(no_lists, config_dict, header.config_hash))
    veh = _lane_change()
    walked = cue(cfg, veh, algorithm="mpc")
    treed = _core.Cueing(str(tree_only), "mpc", tick_rate_hz=cfg.engine.tick_rate_hz).run(
        np.ascontiguousarray(veh)
    )
    assert walked.shape == treed.shape
    assert np.abs(walked - treed).max() <= 1e-9 * (1.0 + np.abs(treed).max())


def _with_bad_neighbour(trend_path, value: int) -> list[AxisTable]:  # type: ignore[no-untyped-def]
    _, _, axes = table_io.read(trend_path)
    out = []
    for a in axes:
        if a.neighbours.shape[0]:
            bad = a.neighbours.copy()
            bad[0] = value
            a = dataclasses.replace(a, neighbours=bad)
        out.append(a)
    return out


def test_neighbour_lists_out_of_range_are_refused_by_both_readers(trend_path, tmp_path) -> None:
    header, config_dict, axes = table_io.read(trend_path)
    n_regions = axes[0].region_facet_offsets.shape[0] - 1
    bad = _with_bad_neighbour(trend_path, n_regions)
    with pytest.raises(TableError, match="neighbours"):
        table_io.encode(bad, config_dict, header.config_hash)
    # the Rust reader, on the bytes the Python writer would not produce: the lists' first
    # entry patched in the payload (CRC recomputed)
    from table_bytes import pack, parts

    raw_hash, producer, meta, payload = parts(trend_path.read_bytes())
    spec = meta["axes"][0]["arrays"]["neighbours"]
    at = spec["offset"]
    patched = payload[:at] + int(n_regions).to_bytes(4, "little") + payload[at + 4 :]
    path = tmp_path / "bad_neighbours.mcat"
    path.write_bytes(pack(raw_hash, producer, meta, patched))
    with pytest.raises(Exception, match="neighbours"):
        _core.Table(str(path))
    with pytest.raises(TableError, match="neighbours"):
        table_io.read(path)


def test_the_no_trend_example_is_the_default_without_its_trend() -> None:
    from pathlib import Path

    from mca_server import config
    from mca_server.offline.build_estimate import long_build_warning

    cfg = config.load(Path(__file__).resolve().parents[1] / "examples" / "no-trend.toml")
    base = config.default()
    assert [base.cueing[a].reference_trend_s for a in WALK_AXES] == [0.3, 0.2]
    assert [cfg.cueing[a].reference_trend_s for a in WALK_AXES] == [0.0, 0.0]
    assert cfg.cueing["sway"].reference_decay == 0.97
    assert (cfg.translation, cfg.rotation, cfg.mpc) == (base.translation, base.rotation, base.mpc)
    assert long_build_warning(cfg) is None and long_build_warning(base) is None


def _cut_lists(axis: AxisTable, facets: int) -> AxisTable:
    """``axis`` with nobody listed across its ``facets`` busiest facet rows."""
    counts = np.diff(axis.neighbour_offsets.astype(np.int64))
    cut = np.zeros(counts.shape[0], dtype=bool)
    cut[np.argsort(counts)[-facets:]] = True
    return dataclasses.replace(
        axis,
        neighbours=axis.neighbours[np.repeat(~cut, counts)],
        neighbour_offsets=np.concatenate([[0], np.cumsum(counts * ~cut)]).astype(np.uint32),
    )


def _with_impostor(axis: AxisTable, region: int) -> AxisTable:
    """``axis`` with a copy of ``region`` whose law is off by 1, listed before it in every
    neighbour list and in no leaf: the walk enters it, the tree never answers it."""
    impostor = axis.region_facet_offsets.shape[0] - 1
    fo, ao, no = axis.region_facet_offsets, axis.region_active_offsets, axis.neighbour_offsets
    lo, hi = int(fo[region]), int(fo[region + 1])
    a_lo, a_hi = int(ao[region]), int(ao[region + 1])
    lists: list[list[int]] = []
    for k in range(axis.facets.shape[0]):
        lists.append([])
        for r in axis.neighbours[no[k] : no[k + 1]].tolist():
            lists[-1] += [impostor, r] if r == region else [r]
    lists += [list(lst) for lst in lists[lo:hi]]  # the impostor's own facets: region's lists
    sizes = np.array([len(lst) for lst in lists], dtype=np.int64)
    return dataclasses.replace(
        axis,
        facets=np.vstack([axis.facets, axis.facets[lo:hi]]),
        region_facet_offsets=np.append(axis.region_facet_offsets, hi - lo + axis.facets.shape[0]),
        laws=np.concatenate([axis.laws, axis.laws[region : region + 1] + 1.0]),
        active=np.concatenate([axis.active, axis.active[a_lo:a_hi]]),
        region_active_offsets=np.append(
            axis.region_active_offsets, a_hi - a_lo + axis.active.shape[0]
        ),
        neighbours=np.array([r for lst in lists for r in lst], dtype=np.uint32),
        neighbour_offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.uint32),
    )


def test_the_builder_verifies_the_walk_on_the_file_before_it_replaces_the_target(
    trend_path, tmp_path
) -> None:
    header, config_dict, axes = table_io.read(trend_path)
    assert verify_walk(trend_path, axes) == 20_000 * len(WALK_AXES)
    core = _core.Table(str(trend_path))
    sway = next(a for a in axes if a.name == "sway")
    thetas = np.ascontiguousarray(jumpy_sequence(sway, 20_000, 0))
    regions = core.evaluate_many("sway", thetas)[1]
    busiest = int(np.bincount(regions).argmax())
    cfg = fast_trend_config()
    import mca_server.offline.table_builder as tb

    # lists that miss neighbours cost the walk tree searches, never an answer
    cut = [_cut_lists(a, 200) if a.name == "sway" else a for a in axes]
    cut_path = tmp_path / "cut.mcat"
    cut_path.write_bytes(table_io.encode(cut, config_dict, header.config_hash))
    assert verify_walk(cut_path, cut) == 20_000 * len(WALK_AXES)
    cut_walk = _core.Table(str(cut_path)).walk_many("sway", thetas)
    assert np.array_equal(cut_walk[2], core.evaluate_many("sway", thetas)[2])
    # a region the walk enters but the tree never answers, with another law: refused, and
    # nothing is written
    bad = [_with_impostor(a, busiest) if a.name == "sway" else a for a in axes]
    target = tmp_path / "t.mcat"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tb, "build_table", lambda *a, **k: bad)
        with pytest.raises(BuildError, match="axis 'sway': walk verification failed"):
            tb.build_to_file(cfg, target)
    assert not target.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["cut.mcat"]
