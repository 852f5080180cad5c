"""The scenario schema: one YAML file says everything a run needs.

Every constant of the world model (docs/model.md) is a field here with the
default the model page gives. Models forbid unknown keys so that a typo in a
scenario file is an error, not a silently ignored setting.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Probability = Annotated[float, Field(ge=0, le=1)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Problem(StrEnum):
    """Which decision problem the scenario poses (thesis ch. 3 or ch. 4)."""

    PACKET_LOSS = "packet_loss"
    AOI = "aoi"


class Home(_Model):
    """WGS-84 position of the local NED origin (the area's south-west corner)."""

    lat_deg: Annotated[float, Field(ge=-90, le=90)] = 41.1780
    lon_deg: Annotated[float, Field(ge=-180, le=180)] = -8.5960
    alt_m: float = 0.0


class Area(_Model):
    size_m: tuple[PositiveFloat, PositiveFloat] = (1000.0, 1000.0)
    """Extent (north, east) of the field in metres."""
    home: Home = Home()


class TimeConfig(_Model):
    dt_frame_s: PositiveFloat = 1.0
    """Decision frame: every UAV decides once per frame."""
    duration_s: PositiveFloat = 120.0
    """Episode (mission) length; the episode has duration_s / dt_frame_s frames."""
    physics_hz: PositiveFloat = 100.0
    """Vehicle integration rate inside the SITL."""
    train_substeps: Annotated[int, Field(ge=1, le=1000)] = 10
    """Vehicle integration sub-steps per frame in the in-process envs."""

    @model_validator(mode="after")
    def _whole_frames(self) -> TimeConfig:
        frames = self.duration_s / self.dt_frame_s
        if abs(frames - round(frames)) > 1e-9 or round(frames) < 1:
            raise ValueError(
                f"duration_s ({self.duration_s}) must be a whole number (>= 1) of "
                f"dt_frame_s ({self.dt_frame_s})"
            )
        return self

    @property
    def frames(self) -> int:
        return round(self.duration_s / self.dt_frame_s)


class Layout(StrEnum):
    UNIFORM = "uniform"
    NORMAL = "normal"
    SQUARE = "square"
    CLUSTERS = "clusters"
    FILE = "file"


class InitialFill(StrEnum):
    EMPTY = "empty"
    FULL = "full"
    UNIFORM = "uniform"


class Sensors(_Model):
    count: Annotated[int, Field(ge=1, le=100_000)] = 30
    layout: Layout = Layout.UNIFORM
    seed: int = 0
    """Seed of the field layout (the field is fixed for a scenario; episodes vary the rest)."""
    file: str | None = None
    """CSV of north_m,east_m rows (layout: file); relative to the scenario file."""
    clusters: Annotated[int, Field(ge=1)] = 4
    """Number of clusters (layout: clusters)."""
    cluster_sigma_m: PositiveFloat = 60.0
    queue_len: Annotated[int, Field(ge=1)] = 40
    """D: queue capacity in packets."""
    lambda_pkt: Probability = 0.3
    """Bernoulli packet-arrival probability per frame."""
    battery_levels: Annotated[int, Field(ge=1)] = 50
    """E: battery capacity in energy units."""
    energy_unit_j: PositiveFloat = 1e-3
    """Energy of one battery unit (J); the thesis' literal reading is 1.0 (see docs/model.md)."""
    lambda_energy: Probability = 0.2
    """Bernoulli harvesting probability per frame (one unit)."""
    initial_queue: InitialFill = InitialFill.UNIFORM
    initial_battery: InitialFill = InitialFill.UNIFORM
    initial_aoi_s: NonNegFloat = 0.0

    @model_validator(mode="after")
    def _file_layout(self) -> Sensors:
        if self.layout is Layout.FILE and not self.file:
            raise ValueError("layout 'file' needs 'file': a CSV of north_m,east_m rows")
        return self


class Fading(StrEnum):
    RAYLEIGH = "rayleigh"
    NONE = "none"


class Channel(_Model):
    carrier_hz: PositiveFloat = 2e9
    los_a: float = 9.61
    los_b: float = 0.16
    eta_los_db: float = 1.0
    eta_nlos_db: float = 20.0
    bandwidth_hz: PositiveFloat = 20e6
    noise_psd_dbm_hz: float = -174.0
    noise_figure_db: float = 7.0
    fading: Fading = Fading.RAYLEIGH
    tau_csi_s: NonNegFloat = 2e-3
    """Delay between the beacon reply (channel estimate) and the data."""
    fade_margin_db: NonNegFloat = 3.0
    k1: PositiveFloat = 0.2
    k2: PositiveFloat = 3.0
    ber: Annotated[float, Field(gt=0, lt=1)] = 0.05
    p_max_w: PositiveFloat = 0.1
    slot_s: PositiveFloat = 0.1
    """Data slot of a frame; also the transmit time t_tx."""
    max_modulation: Annotated[int, Field(ge=1, le=10)] = 5
    coverage_radius_m: PositiveFloat | None = 250.0
    """Horizontal radio range of a UAV; null: the radio reaches the whole field."""

    @model_validator(mode="after")
    def _ber_below_k1(self) -> Channel:
        if self.ber >= self.k1:
            raise ValueError(f"ber ({self.ber}) must be below k1 ({self.k1}): ln(k1/ber) > 0")
        return self


class Limits(_Model):
    v_min_m_s: NonNegFloat = 0.0
    v_max_m_s: PositiveFloat = 25.0
    v_min_cruise_m_s: NonNegFloat = 5.0
    """Lower end of the cruise band the learning envs' speed decisions use."""
    v_up_max_m_s: PositiveFloat = 3.0
    v_down_max_m_s: PositiveFloat = 1.5
    a_max_m_s2: PositiveFloat = 5.0
    tau_v_s: PositiveFloat = 0.3
    kp_pos_per_s: PositiveFloat = 1.0

    @model_validator(mode="after")
    def _ordered(self) -> Limits:
        if not self.v_min_m_s <= self.v_min_cruise_m_s <= self.v_max_m_s:
            raise ValueError(
                "speeds must satisfy v_min_m_s <= v_min_cruise_m_s <= v_max_m_s, got "
                f"{self.v_min_m_s}, {self.v_min_cruise_m_s}, {self.v_max_m_s}"
            )
        return self


class Propulsion(_Model):
    """Rotary-wing propulsion power (Zeng, Xu & Zhang 2019)."""

    p0_w: PositiveFloat = 79.86
    pi_w: PositiveFloat = 88.63
    u_tip_m_s: PositiveFloat = 120.0
    v0_m_s: PositiveFloat = 4.03
    d0: NonNegFloat = 0.6
    rho_kg_m3: PositiveFloat = 1.225
    solidity: PositiveFloat = 0.05
    rotor_area_m2: PositiveFloat = 0.503


class TrajectoryKind(StrEnum):
    LAWNMOWER = "lawnmower"
    CIRCLE = "circle"
    FILE = "file"
    NONE = "none"


class Trajectory(_Model):
    kind: TrajectoryKind = TrajectoryKind.NONE
    waypoints: Annotated[int, Field(ge=2, le=10_000)] = 20
    """Waypoints per UAV loop (lawnmower, circle)."""
    file: str | None = None
    """CSV of uav,north_m,east_m rows (kind: file); relative to the scenario file."""
    acceptance_radius_m: PositiveFloat = 5.0

    @model_validator(mode="after")
    def _file_kind(self) -> Trajectory:
        if self.kind is TrajectoryKind.FILE and not self.file:
            raise ValueError("kind 'file' needs 'file': a CSV of uav,north_m,east_m rows")
        return self


class StartLayout(StrEnum):
    TRAJECTORY = "trajectory"
    """At each UAV's first waypoint."""
    HOME = "home"
    """Side by side along the south edge, near the origin."""
    GRID = "grid"
    """Spread on a regular grid over the area."""
    LIST = "list"
    """Given in start_positions_m."""
    RANDOM = "random"
    """Uniformly random over the area, drawn anew for every episode."""


class Fleet(_Model):
    count: Annotated[int, Field(ge=1, le=1000)] = 3
    altitude_m: PositiveFloat = 120.0
    limits: Limits = Limits()
    wind_sigma_m_sqrt_s: NonNegFloat = 0.5
    gps_noise_m: NonNegFloat = 0.3
    """SITL: standard deviation of the GPS_RAW_INT position noise (0 turns it off)."""
    battery_wh: PositiveFloat = 100.0
    propulsion: Propulsion = Propulsion()
    trajectory: Trajectory = Trajectory()
    speed_levels_m_s: tuple[PositiveFloat, ...] = (5.0, 10.0, 15.0, 20.0, 25.0)
    start: StartLayout = StartLayout.GRID
    start_positions_m: tuple[tuple[float, float], ...] | None = None
    """(north_m, east_m) per UAV, for start: list."""

    @model_validator(mode="after")
    def _consistent(self) -> Fleet:
        if self.start is StartLayout.LIST:
            if self.start_positions_m is None or len(self.start_positions_m) != self.count:
                got = 0 if self.start_positions_m is None else len(self.start_positions_m)
                raise ValueError(
                    f"start 'list' needs start_positions_m with one (north_m, east_m) per UAV: "
                    f"{self.count} expected, {got} given"
                )
        if self.start is StartLayout.TRAJECTORY and self.trajectory.kind is TrajectoryKind.NONE:
            raise ValueError("start 'trajectory' needs a trajectory (kind is 'none')")
        lim = self.limits
        for v in self.speed_levels_m_s:
            if not lim.v_min_cruise_m_s <= v <= lim.v_max_m_s:
                raise ValueError(
                    f"speed level {v} m/s lies outside the cruise band "
                    f"[{lim.v_min_cruise_m_s}, {lim.v_max_m_s}] m/s"
                )
        return self


class PolicyConfig(_Model):
    default: str = "chsa"
    """A heuristic name (see `uasnet eval --help`) or a path to an exported policy."""
    per_uav: dict[int, str] = Field(default_factory=dict)
    """Overrides by UAV index (0-based)."""


class Network(_Model):
    bind_address: str = "127.0.0.1"
    api_base_port: Annotated[int, Field(ge=1024, le=65000)] = 14540
    gcs_port: Annotated[int, Field(ge=1024, le=65535)] = 14550
    signing_key_hex: str | None = None
    """64 hex characters: a MAVLink 2 signing key for every link (required off loopback)."""


class Run(_Model):
    seed: int = 0
    speedup: PositiveFloat = 1.0
    output_dir: str = "results"
    episodes: Annotated[int, Field(ge=1)] = 1


class Scenario(_Model):
    """A complete run description (see docs/model.md for every constant)."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")]
    description: str = ""
    problem: Problem
    aoi_modulation: Annotated[int, Field(ge=1, le=10)] = 5
    """Fixed modulation of the AoI problem (MODEL.md section 8)."""
    area: Area = Area()
    time: TimeConfig = TimeConfig()
    sensors: Sensors = Sensors()
    channel: Channel = Channel()
    fleet: Fleet = Fleet()
    policy: PolicyConfig = PolicyConfig()
    network: Network = Network()
    run: Run = Run()
    source_dir: str | None = Field(default=None, exclude=True)
    """Folder of the scenario file (for relative paths); not part of the file."""

    @model_validator(mode="after")
    def _cross_checks(self) -> Scenario:
        if (
            self.problem is Problem.PACKET_LOSS
            and self.fleet.trajectory.kind is TrajectoryKind.NONE
        ):
            raise ValueError(
                "problem 'packet_loss' flies preconfigured trajectories: "
                "set fleet.trajectory.kind to lawnmower, circle or file"
            )
        if self.aoi_modulation > self.channel.max_modulation:
            raise ValueError(
                f"aoi_modulation ({self.aoi_modulation}) exceeds channel.max_modulation "
                f"({self.channel.max_modulation})"
            )
        if self.fleet.start_positions_m is not None:
            n, e = self.area.size_m
            for k, (pn, pe) in enumerate(self.fleet.start_positions_m):
                if not (0 <= pn <= n and 0 <= pe <= e):
                    raise ValueError(
                        f"fleet.start_positions_m[{k}] = ({pn}, {pe}) lies outside the area "
                        f"[0, {n}] x [0, {e}] m"
                    )
        return self

    @property
    def frames(self) -> int:
        return self.time.frames


ProblemName = Literal["packet_loss", "aoi"]
