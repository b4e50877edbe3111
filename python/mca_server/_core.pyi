"""The Rust core (``crates/mca_core``) seen from Python; built by maturin from ``crates/mca_py``.

Hand-written stubs, checked by ``python -m mypy.stubtest mca_server._core``. Errors are the
classes of ``mca_server.errors``: ``TableError`` (bad table file or path), ``ConfigError``
(bad metadata config or engine settings), ``InputError`` (bad argument, array shape, sample),
``StateError`` (request invalid in the current state), ``BuildError`` (the offline tree
build failed), ``McaError`` (OS failure, a worker thread panicked). The one mapping place is
``crates/mca_py/src/errors.rs``.
"""

from collections.abc import Callable, Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import Any, Self, final

import numpy as np
from numpy.typing import NDArray

from mca_server.log.recorder import RecorderStats

__all__ = [
    "COMMAND_COLUMNS",
    "TABLE_ARRAYS",
    "TICK_COLUMNS",
    "Cueing",
    "DofBounds",
    "Engine",
    "Hexapod",
    "Link",
    "McapLog",
    "Query",
    "Table",
    "__version__",
    "axis_bounds",
    "build_tree",
    "decode_vehicle_motion",
    "encode_platform_command",
    "monotonic_ns",
    "order_candidates",
    "region_neighbours",
]

__version__: str

#: First moves a Python law returns (``Cueing.run_with_law``).
_Moves = NDArray[np.float64] | Sequence[float]

#: The 19 output columns (contract): t,x,y,z,roll,pitch,yaw,vx,vy,vz,ax,ay,az,
#: roll_rate,pitch_rate,yaw_rate,fx,fy,fz.
COMMAND_COLUMNS: tuple[str, ...]
#: The per-tick diagnostics row: tick, t_s, deadline_ns, start_ns, end_ns, lateness_us,
#: compute_us, state (0..4), input_seq, input_receive_ns, region_{surge,sway,heave,yaw},
#: inside_mask (bit per axis), bound_{surge,sway,heave,yaw}, tilt_bound_{surge,sway}.
TICK_COLUMNS: tuple[str, ...]
#: Every array of a table axis as the Rust reader defines it, in file order:
#: ``(name, dtype, required)`` with dtype ``f64`` | ``u32`` | ``i32`` | ``u64``.
TABLE_ARRAYS: tuple[tuple[str, str, bool], ...]

@final
class DofBounds:
    """The bounds the core clamps one DOF's command by (units of that DOF: m or rad)."""

    @property
    def pos_max(self) -> float: ...
    @property
    def vel_max(self) -> float: ...
    @property
    def acc_max(self) -> float: ...
    def saturate(self, x: float, v: float, u_law: float, dt_s: float) -> tuple[float, int]:
        """``u_law`` clamped at state ``(x, v)`` for one tick of ``dt_s``: braking law,
        velocity limit, ±acc_max, viability guard; ``(acceleration, bound code)`` with codes
        0 none, 1 braking, 2 velocity limit, 3 performance, 4 viability."""

def axis_bounds(config_json: str) -> dict[str, tuple[DofBounds, DofBounds | None]]:
    """``{axis: (linear DOF, tilt DOF or None)}`` of every cueing axis for the online config
    ``config_json`` (``json.dumps(Config.to_dict())``); ConfigError names a bad key."""

def monotonic_ns() -> int:
    """``CLOCK_MONOTONIC`` in ns, the clock of ``time.monotonic_ns()`` on Linux."""

def build_tree(
    facets: NDArray[np.float64],
    facet_offsets: NDArray[np.uint32],
    vertices: NDArray[np.float64],
    vertex_offsets: NDArray[np.uint32],
    *,
    candidates: int,
    seed: int,
    max_depth: int,
    min_split: int,
    dup_limit: float,
    big_node: int,
    big_dup_limit: float,
) -> tuple[
    NDArray[np.float64],
    NDArray[np.int32],
    NDArray[np.uint32],
    NDArray[np.uint32],
    NDArray[np.uint32],
]:
    """The point-location tree of regions (``mca_core::offline::tree_build``; GIL released).

    ``facets`` stacks every region's rows ``[a, c]`` (``a·θ ≤ c``), region r owning rows
    ``facet_offsets[r]:facet_offsets[r+1]``; ``vertices`` (``[V, n]``) and
    ``vertex_offsets`` likewise (a region without vertices is listed on both sides of
    every split). Returns ``(tree_hyperplanes [n_nodes, n+1], tree_children [n_nodes, 2],
    leaf_offsets, leaf_regions, leaf_depths)``; seeded, the same on every machine.
    Malformed input raises ``InputError``."""

def region_neighbours(
    facets: NDArray[np.float64],
    facet_offsets: NDArray[np.uint32],
    vertices: NDArray[np.float64],
    vertex_offsets: NDArray[np.uint32],
    *,
    tol: float,
    threads: int,
) -> tuple[NDArray[np.uint32], NDArray[np.uint32]]:
    """Per facet row, the regions across it: ``(neighbour_offsets, neighbours)``
    (``mca_core::offline::neighbours``; offline, GIL released)."""

def order_candidates(
    facets: NDArray[np.float64],
    facet_offsets: NDArray[np.uint32],
    theta_min: NDArray[np.float64],
    theta_max: NDArray[np.float64],
    tree_hyperplanes: NDArray[np.float64],
    tree_children: NDArray[np.int32],
    leaf_offsets: NDArray[np.uint32],
    leaf_regions: NDArray[np.uint32],
    *,
    samples: int,
    seed: int,
    threads: int,
) -> tuple[NDArray[np.uint32], NDArray[np.uint64], NDArray[np.uint64]]:
    """Each leaf's candidates sorted by the samples they hold first
    (``mca_core::offline::tree_order``; offline, GIL released).

    ``samples`` seeded θ uniform in ``[theta_min, theta_max]`` descend the tree (left iff
    ``h·θ ≤ c``) and scan their leaf's candidates in the given order; the first containing
    θ (every ``a·θ − c ≤ 1e-9``) gets a hit, and every facet that rejects θ in a candidate
    before it counts one. Returns ``(leaf_regions, hits per new entry, rejects per facet
    row)``, each leaf sorted by hits, most first (stable). The same for any ``threads``
    and on every machine. Malformed input raises ``InputError``."""

@final
class Table:
    """A ``.mcat`` table loaded and validated by the Rust reader (TableError otherwise)."""

    def __new__(cls, path: str | PathLike[str]) -> Self: ...
    @property
    def axes(self) -> list[str]:
        """Names of the axes, in file order."""
    @property
    def config_hash(self) -> str:
        """SHA-256 (hex) of the config the table was built from."""
    @property
    def producer(self) -> str:
        """Who wrote the file, e.g. ``mca 0.1.0``."""
    @property
    def path(self) -> Path:
        """The file it was loaded from."""
    def n_regions(self, axis: str) -> int:
        """Number of critical regions of ``axis``."""
    def n_theta(self, axis: str) -> int:
        """Dimension of the parameter vector θ of ``axis``."""
    def n_u(self, axis: str) -> int:
        """Dimension of the first move u of ``axis``."""
    def max_tests(self, axis: str) -> int:
        """Exact worst-case number of hyperplane tests of one query."""
    def theta_box(self, axis: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(theta_min, theta_max) of the parameter box."""
    def locate(
        self, axis: str, theta: NDArray[np.float64], sequential: bool = False
    ) -> tuple[int, bool, int]:
        """(region, inside, hyperplane tests) of θ: tree descent, or a linear scan over
        every region with ``sequential=True``. θ is not clamped into the box."""
    def evaluate(self, axis: str, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """First move u*(θ) of the located region (the fallback region's law where θ is
        outside every region: Rust semantics, never None). θ is not clamped."""
    def evaluate_many(
        self, axis: str, thetas: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_], NDArray[np.uint32]]:
        """Evaluate each row of ``thetas`` (k, n_theta): (u (k, n_u), region (k,),
        inside (k,), tests (k,)). GIL released."""
    def walk_many(
        self, axis: str, thetas: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_], NDArray[np.uint32]]:
        """Locate the rows of ``thetas`` (k, n_theta) in order as one cue does: on a table
        with neighbour lists each walks from the previous row's region (the first by the
        tree); (u, region, inside, tests) as ``evaluate_many``. GIL released."""

@final
class Cueing:
    """One cueing instance for offline use and tests (single thread).

    ``algorithm`` is ``"mpc"`` (the table's explicit MPC) or ``"washout"`` (classical
    washout of the seed's Table 1). ``supervised=False`` starts running at neutral with no
    engage ramp and no stale-input parking; ``True`` starts idle like the service.
    """

    MAX_OUTPUT_BYTES: int  # the most bytes the commands of one run or replay may take
    ROW_BYTES: int  # bytes of one 19-column command row

    def __new__(
        cls,
        table_path: str | PathLike[str],
        algorithm: str = "mpc",
        tick_rate_hz: float = 1000.0,
        supervised: bool = False,
    ) -> Self: ...
    def step(self, sample: Sequence[float] | None = None) -> NDArray[np.float64]:
        """Hand over ``sample`` = [seq, t, ax, ay, az, p, q, r] (or None: no new input) and
        run one tick; returns the 19-column command. A rejected sample is counted, the
        previous reference held (see ``last_verdict``)."""
    def push(self, sample: Sequence[float]) -> str:
        """Hand over one sample [seq, t, ax, ay, az, p, q, r] without ticking (as the engine
        does with several samples in one tick); "accepted" or the rejection reason."""
    def run(self, vehicle: NDArray[np.float64]) -> NDArray[np.float64]:
        """Cue a whole drive: (n, 7) C-contiguous float64 [t, ax, ay, az, p, q, r] at any
        rate → (m, 19) at the tick rate (zero-order hold, t from the first row's to the
        last's). A fresh offline run, independent of ``step``; GIL released; InputError if t
        does not increase."""
    def run_with_law(
        self,
        vehicle: NDArray[np.float64],
        law: Callable[
            [str, NDArray[np.float64]], tuple[NDArray[np.float64] | Sequence[float], bool]
        ],
    ) -> tuple[NDArray[np.float64], int]:
        """As ``run``, with the first move of every MPC axis from ``law(axis, theta) ->
        (moves, feasible)`` instead of the table (θ clamped into the table's box); the core
        keeps θ, saturation, supervisor and integration. ``(rows, calls that said
        infeasible)``. Holds the GIL; an exception of ``law`` is raised when the run ends.
        InputError for the washout algorithm or a wrong number of moves."""
    def replay(
        self,
        n_ticks: int,
        inputs: NDArray[np.float64],
        requests: Sequence[tuple[int, str]],
    ) -> NDArray[np.float64]:
        """Re-run a logged session in one call, GIL released: ``n_ticks`` ticks starting at
        this Cueing's next tick ``t0 = counters["ticks"]``. ``inputs`` (k, 9) C-contiguous
        float64 rows [tick, seq, t, ax, ay, az, p, q, r], sorted by tick (stable order within
        a tick); ``requests`` (tick, "engage" | "park" | "estop" | "reset"). Per tick, as the
        engine: that tick's requests in order (a refusal is ignored, as the engine only
        reports it), then every input row of that tick (``push``), then one tick. Returns the
        (n_ticks, 19) commands, equal bit for bit to the ``request``/``push``/``step`` loop.
        InputError (before anything runs) for a tick outside [t0, t0 + n_ticks), unsorted
        rows, a bad shape, seq or request name. Afterwards ``last_tick`` and
        ``last_verdict`` describe the last tick."""
    def request(self, req: str) -> None:
        """``"engage"`` | ``"park"`` | ``"estop"`` | ``"reset"``; StateError if invalid now."""
    @property
    def state(self) -> str:
        """``"idle"`` | ``"engaging"`` | ``"running"`` | ``"parking"`` | ``"fault"``."""
    @property
    def counters(self) -> dict[str, int]:
        """accepted, rejected_nonfinite, rejected_range, rejected_order, fallback_ticks, ticks."""
    @property
    def run_counters(self) -> dict[str, int]:
        """Counters of the last ``run``: the keys of ``counters``."""
    @property
    def limits(self) -> dict[str, dict[str, float]]:
        """Configured limits per platform axis: surge/sway/heave → position_m, velocity_m_s,
        acceleration_m_s2; roll/pitch/yaw → angle_rad, rate_rad_s, acceleration_rad_s2."""
    @property
    def last_verdict(self) -> str | None:
        """Verdict on the last ``step``'s sample: None (no sample), ``"accepted"``, or the
        reason: ``"nonfinite"``, ``"out_of_range"``, ``"duplicate"``, ``"out_of_order"``."""
    @property
    def last_tick(self) -> NDArray[np.float64]:
        """Diagnostics of the last ``step`` as a TICK_COLUMNS row (timing columns 0)."""
    @property
    def tick_rate_hz(self) -> float:
        """Ticks per second."""

@final
class Engine:
    """The real-time tick thread (Rust, GIL-free): absolute deadlines, sleep then spin the
    last ``spin_us`` (default 0: no spin), optional SCHED_FIFO (``realtime_priority`` 1..99,
    default 0 here, 50 in the server's config; failure is reported in ``status()``, not
    raised). Inputs, requests, records and events cross in bounded
    lock-free queues of ``queue_capacity``; the tick never blocks or allocates.

    ``phase_lock=True``: the grid slews by at most 20 µs per tick until the latest input
    arrives ``phase_target_us`` (default 50 µs; ConfigError unless below the period) before
    the tick deadline (circular mean of deadline − receive time over ~16 inputs); without
    inputs for 100 ticks it holds the grid. State in ``status()``.

    ``input_wait_us`` (default 300 µs; 0 = off; ConfigError unless below the period): while
    inputs come at the tick rate (at least 15 samples over the last 16 ticks), a tick that
    finds none queued at its deadline sleeps until one is pushed (the push wakes it) or this
    long has passed, then runs
    (its start, hence its lateness, includes the wait; the grid does not move). A stopped
    sender costs two waits. Counted in ``status()`` (``input_waits``,
    ``input_wait_timeouts``).

    ``early_start_us`` (default 200 µs; 0 = off; ConfigError unless below the period): while
    inputs come (one taken in the last 32 ticks) the thread sleeps until this long before
    each deadline, then starts the tick as soon as an input is pushed (the push wakes it) or
    at the deadline, whichever is first: a sample pushed in that window is applied at once
    instead of at the grid point (the grid does not move; one queued before the window
    waits for the deadline)."""

    def __new__(
        cls,
        table_path: str | PathLike[str],
        algorithm: str = "mpc",
        tick_rate_hz: float = 1000.0,
        spin_us: float = 0.0,
        realtime_priority: int = 0,
        queue_capacity: int = 65536,
        supervised: bool = True,
        phase_lock: bool = True,
        phase_target_us: float = 50.0,
        input_wait_us: float = 300.0,
        early_start_us: float = 200.0,
    ) -> Self: ...
    def start(self) -> None:
        """Start the tick thread (StateError if it already runs)."""
    def stop(self) -> None:
        """Stop the tick thread and join it; a no-op when stopped. Can be started again."""
    def push_input(self, seq: int, t_sender_s: float, values: Sequence[float]) -> bool:
        """Hand over one sample, values = [ax, ay, az, p, q, r]; stamped with the receive
        time (monotonic ns) here; never blocks. Every sample is validated in order at the
        next tick (verdict as an event). False = input queue full: dropped and counted."""
    def shift_phase(self, delta_ns: int) -> None:
        """Move the deadline grid by ``delta_ns`` (positive = later ticks), applied at the
        next tick (that one interval is period + delta; no tick skipped or doubled).
        InputError unless |delta_ns| < period; shifts before the next tick add up. With
        ``phase_lock`` the lock pulls the phase back to its target afterwards."""
    def request(self, req: str) -> None:
        """Control request, applied at the next tick (verdict as an event); when stopped,
        applied at once (StateError if invalid in the current state)."""
    def wait(self, timeout_s: float) -> bool:
        """Block, GIL released, until output is ready or ``timeout_s`` passes; True = ready.
        Checks signals every 50 ms (KeyboardInterrupt propagates)."""
    def drain(
        self, max_records: int | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], list[dict[str, Any]]]:
        """Take what was produced: commands (k, 19), ticks (k, len(TICK_COLUMNS)) and the
        events: ``{"kind": "input", seq, t_sender_s, receive_ns, tick, verdict, reason}``,
        ``{"kind": "request", tick, request, accepted}``, ``{"kind": "state", tick, from, to}``."""
    def status(self) -> dict[str, Any]:
        """running, state, ticks, late_ticks (> 1 period), missed_ticks (> 2 ms),
        max_lateness_us, max_compute_us, resyncs, inputs_received, inputs_dropped,
        requests_dropped, records_dropped, events_dropped, realtime ("not_requested" |
        "applied" | "failed" | "pending"), realtime_errno, period_ns, phase_lock ("off" |
        "searching" | "slewing" | "locked" | "holding"), phase_lead_us (filtered deadline −
        latest input receive, None before any input), phase_shift_us (sum of all grid moves),
        phase_target_us, input_wait_us, early_start_us, input_waits, input_wait_timeouts,
        counters (dict)."""
    @property
    def state(self) -> str:
        """Supervisor state as of the last tick."""
    @property
    def running(self) -> bool:
        """True while the tick thread runs."""

_Witness = tuple[int, tuple[float, ...], tuple[float, ...], float]
_Six = tuple[float, float, float, float, float, float]

@final
class Hexapod:
    """A hexapod geometry and its actuator limits (docs/hexapod.md): inverse kinematics and
    the proof that a per-DOF box keeps every actuator within its stroke and speed.

    Poses and rates are ``[x, y, z, roll, pitch, yaw]`` in m and rad (z from neutral). With
    ``rails_x`` / ``rails_y`` the rails carry x / y and the hexapod sees 0 for them.
    ConfigError if a joint is not finite or an actuator has zero length at neutral.
    """

    def __new__(
        cls,
        base_joints: Sequence[Sequence[float]],
        platform_joints: Sequence[Sequence[float]],
        neutral_height_m: float,
        length_min_m: float,
        length_max_m: float,
        velocity_m_s: float,
        rails_x: bool = False,
        rails_y: bool = False,
    ) -> Self: ...
    def actuators(
        self, poses: NDArray[np.float64], rates: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Lengths (m) and length rates (m/s), (n, 6) each, of C-contiguous (n, 6) poses and
        pose rates."""
    def prove(
        self, pose_half: Sequence[float], rate_half: Sequence[float]
    ) -> tuple[str, _Witness | None]:
        """Prove the box ``|q_j| <= pose_half_j``, ``|q̇_j| <= rate_half_j``: ("proven",
        None), or ("violated" | "unproven", (actuator 0-based, pose, rate, length m or speed
        m/s there)). GIL released."""
    def largest_box(
        self, pose_half: Sequence[float], rate_half: Sequence[float]
    ) -> tuple[_Six, _Six]:
        """The largest proven box with these proportions (poses scaled by one factor, rates by
        another; rails axes kept): (pose_half, rate_half). ConfigError if the neutral pose
        leaves a stroke. GIL released."""
    def speed_bound(
        self, pose_half: Sequence[float], rate_half: Sequence[float]
    ) -> tuple[float, float]:
        """(sound upper bound, largest found) of the actuator speed over the box, m/s."""

@final
class Query:
    """A ``control`` or ``config`` query waiting for its answer (``Link.next_query``).
    Dropped unanswered, the querier gets no reply."""

    @property
    def kind(self) -> str:
        """``"control"`` or ``"config"``."""
    @property
    def request(self) -> str:
        """The payload text, else the ``request=`` (or ``cmd=``) parameter; trimmed, lower case."""
    def reply(self, json: str) -> None:
        """Answer on the queryable's key and end the query (McaError if zenoh refuses,
        StateError if it was answered already)."""
    def reply_err(self, json: str) -> None:
        """Answer with an error reply and end the query."""

@final
class Link:
    """The Rust data plane on the server's one zenoh session (crate ``mca_link``), opened
    from ``zenoh_json5`` (McaError naming zenoh's reason if it cannot): the vehicle-motion
    subscriber hands each valid payload to ``engine`` in zenoh's callback thread (malformed
    ones are counted and logged with their bytes); the engine's tick thread puts each
    command on ``<prefix>/<rig>/platform/command`` (express, BLOCK, REAL_TIME) right after
    its tick and queues its log records; after ``start()`` a publisher thread logs the
    engine's events. ``io_priority`` > 0: SCHED_FIFO for that thread and for every thread of
    the process now but ``keep_tids`` and the caller.
    At most ``log_capacity`` per-tick records wait for ``drain_log`` or the publisher thread's
    hand-over to ``record_to``'s writer (every 5 ms; the default holds ~8 s of a hexapod's
    four records per tick); more are dropped and counted (``status()["log_dropped"]``). With
    ``hexapod``, every command passes its runtime guard (a set-point outside the strokes or
    speed is held at the last safe command at rest, counted in
    ``status()["actuator_commands_held"]``, logged as a ``fault`` event and latches fault)
    and its ``ActuatorCommand`` is put on ``<prefix>/<rig>/platform/actuators``
    and logged. At rest (idle or fault, no new input, the command unchanged but for ``t``)
    commands are a heartbeat of ``rest_command_rate_hz`` (InputError unless > 0; at or above
    the tick rate: every tick); the ticks between are logged with ``publish_ns`` 0 and counted in
    ``status()["commands_skipped_at_rest"]``. Nothing here takes the GIL on the data path."""

    def __new__(
        cls,
        engine: Engine,
        zenoh_json5: str,
        prefix: str,
        rig: str,
        io_priority: int = 0,
        keep_tids: Sequence[int] = ...,
        log_capacity: int = 32768,
        query_capacity: int = 64,
        hexapod: Hexapod | None = None,
        rest_command_rate_hz: float = 50.0,
    ) -> Self: ...
    def start(self) -> None:
        """Start the publisher thread and declare the liveliness token ``<prefix>/<rig>/alive``."""
    def stop(self) -> None:
        """Undeclare the token and the subscriber, stop the engine, publish and log the last
        ticks, close the session (GIL released). Idempotent."""
    def next_query(self, timeout_s: float) -> Query | None:
        """The next control/config query, waiting at most ``timeout_s`` (GIL released)."""
    def request(self, request: str, timeout_s: float = 1.0) -> tuple[bool, int]:
        """Queue a control request for the next tick and wait for its verdict:
        (accepted, tick). StateError: queue full, refused while stopped, or no verdict."""
    def put_status(self, json: str) -> None:
        """Put a status document on ``<prefix>/<rig>/status``."""
    def drain_log(
        self, max_records: int = 65536
    ) -> list[tuple[str, list[int], list[int], list[bytes]]]:
        """Up to ``max_records`` log records grouped by topic: (topic, log_ns, publish_ns,
        payloads), CLOCK_MONOTONIC ns, each group in queue order."""
    def record_to(self, log: McapLog) -> None:
        """From now on the publisher thread hands every log record to ``log`` (the Rust
        writer) every few ms, without Python; ``drain_log`` then returns nothing. LogError if
        ``log`` lacks one of the data plane's channels."""
    def pending_log(self) -> int:
        """Log records waiting for ``drain_log``."""
    def status(self) -> dict[str, Any]:
        """``rejected_malformed``, ``dropped_queue_full``, ``commands_published``,
        ``commands_skipped_at_rest``,
        ``put_errors``, ``max_put_us``, ``max_publish_delay_us`` (tick end → put returned),
        ``log_dropped`` (topic → count), ``log_pending``, ``queries_refused``,
        ``io_priority``, ``io_threads_raised``, ``io_threads_refused``, ``io_refused_errno``;
        ``actuator_commands_held`` with a hexapod."""

def encode_platform_command(
    state: int, seq: int, tick: int, stamp_ns: int, input_seq: int, row: Sequence[float]
) -> bytes:
    """The data plane's ``PlatformCommand`` encoder (196 bytes)."""

def decode_vehicle_motion(
    payload: bytes,
) -> tuple[int, int, list[float], list[float]]:
    """The data plane's ``VehicleMotion`` decoder: (seq, stamp_ns, specific_force,
    angular_rate); ProtocolError when the size, header or version is wrong."""

@final
class McapLog:
    """The MCAP log written by a Rust thread (crate ``mca_log``): the file of the Python
    ``Recorder`` (``mca_server.log.recorder``), with its producer methods.

    ``channels`` are ``(topic, schema name, schema encoding, schema bytes, message
    encoding)`` (``mca_server.log.channels.log_channels()``), registered in order;
    ``metadata`` maps record names to string dictionaries and follows the ``mca`` record
    (``version``, ``monotonic_to_unix_offset_ns``); ``attachments`` are ``(name, media type,
    data)``. All of them are written and flushed before the constructor returns. Messages
    are zstd-chunked and flushed every ``flush_interval_s``. ``put*`` never block: a record
    that does not fit in the ``max_queue`` queue is counted in ``dropped``. Times are
    CLOCK_MONOTONIC ns. LogError if the file cannot be created or written, or a topic has no
    channel; InputError for a bad argument.
    """

    def __new__(
        cls,
        path: str | PathLike[str],
        channels: Sequence[tuple[str, str, str, bytes, str]],
        metadata: Mapping[str, Mapping[str, str]] | None,
        attachments: Sequence[tuple[str, str, bytes]],
        library: str,
        flush_interval_s: float = 0.05,
        *,
        version: str = "",
        chunk_size: int = 262144,
        max_queue: int = 65536,
    ) -> Self: ...
    def put(self, topic: str, time_ns: int, data: bytes, publish_ns: int | None = None) -> None:
        """Log one message."""
    def put_many(
        self,
        topic: str,
        times_ns: Sequence[int],
        datas: Sequence[bytes],
        publish_ns: Sequence[int] | None = None,
    ) -> None:
        """Log a batch of messages of one topic."""
    def put_json(self, topic: str, time_ns: int, obj: Any) -> None:
        """Log one JSON message (compact ``json.dumps``)."""
    @property
    def dropped(self) -> int:
        """Records not taken so far (queue full, or the log closed)."""
    @property
    def native_id(self) -> int | None:
        """The OS thread id of the writer thread."""
    @property
    def path(self) -> Path: ...
    def close(self) -> RecorderStats:
        """Write what is queued, finish the file (summary, indexes) and close it (GIL
        released); again: the same stats."""
    def __enter__(self) -> Self: ...
    def __exit__(self, exc_type: object, exc: object, tb: object) -> None: ...
