"""The scenario schema: one YAML file says everything a run needs.

Every constant of the world model (docs/model.md) is a field here with the
default the model page gives. Models forbid unknown keys so that a typo in a
scenario file is an error, not a silently ignored setting. Every number is finite and
bounded, and the sizes of a run (frames, physics steps, UAVs x sensors, ports) are held
to what this machine can run, so that a file that passes `uasnet scenario check` runs.
"""

from __future__ import annotations

import ipaddress
import re
from enum import StrEnum
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from scenarios.errors import UserError

BIG = 1e9
"""Upper bound of the physical constants that have no natural one (finite, representable)."""
PositiveFloat = Annotated[float, Field(gt=0, le=BIG)]
NonNegFloat = Annotated[float, Field(ge=0, le=BIG)]
Probability = Annotated[float, Field(ge=0, le=1)]
Decibels = Annotated[float, Field(ge=-400, le=400)]
Speed = Annotated[float, Field(gt=0, le=200)]
"""m/s: a multirotor's limits (MPC_XY_VEL_MAX is at most 20-25 m/s on real airframes)."""
Seed = Annotated[int, Field(ge=0, lt=2**63)]

MAX_FRAMES = 100_000
MAX_SPEEDUP = 10_000.0
"""run.speedup and every --speedup: real time x at most this."""


def speedup_option(speedup: float) -> float:
    """A --speedup value checked against run.speedup's range (nan and inf fail too)."""
    if not 0 < speedup <= MAX_SPEEDUP:
        raise UserError(f"--speedup must be in (0, {MAX_SPEEDUP:g}], got {speedup}")
    return float(speedup)


MAX_PHYSICS_STEPS_PER_FRAME = 100_000
MAX_UAV_SENSOR_PAIRS = 200_000
"""I x J: the batched world keeps (64 worlds, I, J) float64 arrays (100 MB each at this)."""
AREA_MAX_M = 100_000.0
"""The area is mapped to WGS-84 by a local tangent plane: keep it within 100 km."""
PX4_API_LOCAL_OFFSET = 40
PX4_GCS_LOCAL_OFFSET = 4020


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Problem(StrEnum):
    """Which decision problem the scenario poses (thesis ch. 3 or ch. 4)."""

    PACKET_LOSS = "packet_loss"
    AOI = "aoi"


class Home(_Model):
    """WGS-84 position of the local NED origin (the area's south-west corner)."""

    lat_deg: Annotated[float, Field(ge=-90, le=90)] = 41.1780
    lon_deg: Annotated[float, Field(ge=-180, le=180)] = -8.5960
    alt_m: Annotated[float, Field(ge=-500, le=9000)] = 0.0


class Area(_Model):
    size_m: tuple[
        Annotated[float, Field(ge=1, le=AREA_MAX_M)], Annotated[float, Field(ge=1, le=AREA_MAX_M)]
    ] = (1000.0, 1000.0)
    """Extent (north, east) of the field in metres."""
    home: Home = Home()


class TimeConfig(_Model):
    dt_frame_s: Annotated[float, Field(ge=1e-3, le=3600)] = 1.0
    """Decision frame: every UAV decides once per frame."""
    duration_s: Annotated[float, Field(gt=0, le=1e7)] = 120.0
    """Episode (mission) length; the episode has duration_s / dt_frame_s frames."""
    physics_hz: Annotated[float, Field(ge=1, le=10_000)] = 100.0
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
        if round(frames) > MAX_FRAMES:
            raise ValueError(
                f"duration_s / dt_frame_s = {round(frames)} frames; at most {MAX_FRAMES}"
            )
        steps = self.physics_hz * self.dt_frame_s
        if steps > MAX_PHYSICS_STEPS_PER_FRAME:
            raise ValueError(
                f"physics_hz x dt_frame_s = {steps:g} physics steps per frame; at most "
                f"{MAX_PHYSICS_STEPS_PER_FRAME}"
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
    seed: Seed = 0
    """Seed of the field layout (the field is fixed for a scenario; episodes vary the rest)."""
    file: str | None = None
    """CSV of north_m,east_m rows (layout: file); relative to the scenario file."""
    clusters: Annotated[int, Field(ge=1, le=100_000)] = 4
    """Number of clusters (layout: clusters)."""
    cluster_sigma_m: Annotated[float, Field(gt=0, le=AREA_MAX_M)] = 60.0
    queue_len: Annotated[int, Field(ge=1, le=1_000_000)] = 40
    """D: queue capacity in packets."""
    lambda_pkt: Probability = 0.3
    """Bernoulli packet-arrival probability per frame."""
    battery_levels: Annotated[int, Field(ge=1, le=1_000_000)] = 50
    """E: battery capacity in energy units."""
    energy_unit_j: PositiveFloat = 1e-3
    """Energy of one battery unit (J); the thesis' literal reading is 1.0 (see docs/model.md)."""
    lambda_energy: Probability = 0.2
    """Bernoulli harvesting probability per frame (one unit)."""
    initial_queue: InitialFill = InitialFill.UNIFORM
    initial_battery: InitialFill = InitialFill.UNIFORM
    initial_aoi_s: Annotated[float, Field(ge=0, le=1e7)] = 0.0

    @model_validator(mode="after")
    def _file_layout(self) -> Sensors:
        if self.layout is Layout.FILE and not self.file:
            raise ValueError("layout 'file' needs 'file': a CSV of north_m,east_m rows")
        return self


class Fading(StrEnum):
    RAYLEIGH = "rayleigh"
    NONE = "none"


class Channel(_Model):
    carrier_hz: Annotated[float, Field(ge=1e3, le=1e12)] = 2e9
    los_a: Annotated[float, Field(ge=0, le=1000)] = 9.61
    los_b: Annotated[float, Field(ge=0, le=100)] = 0.16
    eta_los_db: Decibels = 1.0
    eta_nlos_db: Decibels = 20.0
    bandwidth_hz: Annotated[float, Field(ge=1, le=1e12)] = 20e6
    noise_psd_dbm_hz: Decibels = -174.0
    noise_figure_db: Decibels = 7.0
    fading: Fading = Fading.RAYLEIGH
    tau_csi_s: NonNegFloat = 2e-3
    """Delay between the beacon reply (channel estimate) and the data."""
    fade_margin_db: Annotated[float, Field(ge=0, le=100)] = 3.0
    k1: PositiveFloat = 0.2
    k2: PositiveFloat = 3.0
    ber: Annotated[float, Field(gt=0, lt=1)] = 0.05
    p_max_w: PositiveFloat = 0.1
    slot_s: PositiveFloat = 0.1
    """Data slot of a frame; also the transmit time t_tx."""
    max_modulation: Annotated[int, Field(ge=1, le=10)] = 5
    coverage_radius_m: Annotated[float, Field(gt=0, le=1e6)] | None = 250.0
    """Horizontal radio range of a UAV; null: the radio reaches the whole field."""

    @model_validator(mode="after")
    def _ber_below_k1(self) -> Channel:
        if self.ber >= self.k1:
            raise ValueError(f"ber ({self.ber}) must be below k1 ({self.k1}): ln(k1/ber) > 0")
        return self


class Limits(_Model):
    v_min_m_s: Annotated[float, Field(ge=0, le=200)] = 0.0
    v_max_m_s: Speed = 25.0
    v_min_cruise_m_s: Annotated[float, Field(ge=0, le=200)] = 5.0
    """Lower end of the cruise band the learning envs' speed decisions use."""
    v_up_max_m_s: Speed = 3.0
    v_down_max_m_s: Speed = 1.5
    a_max_m_s2: Annotated[float, Field(gt=0, le=1000)] = 5.0
    tau_v_s: Annotated[float, Field(gt=0, le=100)] = 0.3
    kp_pos_per_s: Annotated[float, Field(gt=0, le=1000)] = 1.0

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
    acceptance_radius_m: Annotated[float, Field(gt=0, le=AREA_MAX_M)] = 5.0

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
    altitude_m: Annotated[float, Field(gt=0, le=10_000)] = 120.0
    limits: Limits = Limits()
    wind_sigma_m_sqrt_s: Annotated[float, Field(ge=0, le=100)] = 0.5
    gps_noise_m: Annotated[float, Field(ge=0, le=1000)] = 0.3
    """SITL: standard deviation of the GPS_RAW_INT position noise (0 turns it off)."""
    battery_wh: PositiveFloat = 100.0
    propulsion: Propulsion = Propulsion()
    trajectory: Trajectory = Trajectory()
    speed_levels_m_s: Annotated[tuple[Speed, ...], Field(min_length=1, max_length=100)] = (
        5.0,
        10.0,
        15.0,
        20.0,
        25.0,
    )
    start: StartLayout = StartLayout.GRID
    start_positions_m: Annotated[tuple[tuple[float, float], ...], Field(max_length=1000)] | None = (
        None
    )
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


PolicyName = Annotated[str, Field(min_length=1, max_length=4096)]


class PolicyConfig(_Model):
    default: PolicyName = "chsa"
    """A heuristic name (see `uasnet eval --help`) or a path to an exported policy."""
    per_uav: Annotated[
        dict[Annotated[int, Field(ge=0, lt=1000)], PolicyName], Field(max_length=1000)
    ] = Field(default_factory=dict)
    """Overrides by UAV index (0-based)."""


class Network(_Model):
    bind_address: str = "127.0.0.1"
    """An IPv4 address of this machine (0.0.0.0: every interface)."""
    api_base_port: Annotated[int, Field(ge=1024, le=65000)] = 14540
    gcs_port: Annotated[int, Field(ge=1024, le=65535)] = 14550
    signing_key_hex: str | None = None
    """64 hex characters: a MAVLink 2 signing key for every link (required off loopback)."""

    @field_validator("bind_address")
    @classmethod
    def _ipv4(cls, value: str) -> str:
        try:
            ipaddress.IPv4Address(value)
        except ValueError:
            raise ValueError("expected an IPv4 address such as 127.0.0.1 or 0.0.0.0") from None
        return value

    @field_validator("signing_key_hex")
    @classmethod
    def _key(cls, value: str | None) -> str | None:
        if value is not None and not re.fullmatch(r"[0-9A-Fa-f]{64}", value):
            raise ValueError("expected 64 hexadecimal characters (a 32-byte key)")
        return value

    @model_validator(mode="after")
    def _signed_off_loopback(self) -> Network:
        if not ipaddress.IPv4Address(self.bind_address).is_loopback and not self.signing_key_hex:
            raise ValueError(
                f"bind_address {self.bind_address} is not loopback: MAVLink signing is "
                "required there; set signing_key_hex to 64 hex characters"
            )
        return self


class Run(_Model):
    seed: Seed = 0
    speedup: Annotated[float, Field(gt=0, le=MAX_SPEEDUP)] = 1.0
    output_dir: Annotated[str, Field(min_length=1, max_length=4096)] = "results"
    episodes: Annotated[int, Field(ge=1, le=1_000_000)] = 1


class Scenario(_Model):
    """A complete run description (see docs/model.md for every constant)."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")]
    description: Annotated[str, Field(max_length=100_000)] = ""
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
        n_uav = self.fleet.count
        if n_uav * self.sensors.count > MAX_UAV_SENSOR_PAIRS:
            raise ValueError(
                f"fleet.count x sensors.count = {n_uav} x {self.sensors.count}; at most "
                f"{MAX_UAV_SENSOR_PAIRS} UAV-sensor pairs"
            )
        bad = [k for k in self.policy.per_uav if k >= n_uav]
        if bad:
            raise ValueError(
                f"policy.per_uav names UAV {bad[0]}, but the fleet has UAVs 0..{n_uav - 1}"
            )
        net = self.network
        for what, last in (
            ("network.api_base_port", net.api_base_port + PX4_API_LOCAL_OFFSET + n_uav - 1),
            ("network.gcs_port", net.gcs_port + PX4_GCS_LOCAL_OFFSET + n_uav - 1),
        ):
            if last > 65535:
                raise ValueError(
                    f"{what}: vehicle {n_uav - 1} would listen on UDP port {last} (the PX4 "
                    f"layout: +{PX4_API_LOCAL_OFFSET if 'api' in what else PX4_GCS_LOCAL_OFFSET}"
                    f" + k); ports end at 65535"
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
