"""The robot spec: one YAML file per robot, loaded into these pydantic models.

Every model forbids unknown keys (a typo must not silently fall back to a
default on a robot). Cross-field rules are small ``_check_*`` validators whose
messages say why the rule exists, usually a trap from the seed's field report
or from FIELD_NOTES.md. Rules that the seed's own robot breaks on purpose are
warnings. The slam section's rules need the slam_toolbox table: the loader applies
them after these models validate (:mod:`.resolve`) and hands the resolved parameter
set to the spec, which carries it as :attr:`RobotSpec.resolved_slam`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

from mapkeeper.schema._types import (
    AbsPath,
    Bytes,
    DomainId,
    FrameId,
    HostName,
    Meters,
    MetersPositive,
    PackageName,
    ParamName,
    Ratio,
    RespawnDelay,
    RmwImplementation,
    SafeName,
    Seconds,
    StrictChoice,
    Text,
    TopicName,
    UnitName,
    WatchdogSeconds,
    refuse_control,
)
from mapkeeper.schema.slam import ResolvedSlam

__all__ = [
    "Frames",
    "GrowthGuard",
    "Keeping",
    "Keepout",
    "KeepoutMaskYaml",
    "Lidar",
    "MappingPolicy",
    "Maps",
    "Nav2Node",
    "Navigation",
    "ParamValue",
    "RobotInfo",
    "RobotSpec",
    "SaveAfterDrive",
    "Services",
    "Slam",
    "SlamOverride",
    "Topics",
]

ParamValue = bool | int | float | Text | list[float] | list[int] | list[Text]
"""A value a ROS parameter may take in YAML (checked against the declared type by the slam table)."""


class _Model(BaseModel):
    # strict: no coercion between YAML's types (`history: true` is not 1, `enabled: 1` not true, "10" not 10);
    # an integer still counts where a float is expected.
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, validate_default=True, defer_build=True)


class RobotInfo(_Model):
    """Who the robot is and where its generated files live on it."""

    name: SafeName = Field(description="robot name; used in comments, unit descriptions and file names")
    host: HostName = Field(description="inventory host name (Ansible inventory_hostname)")
    user: SafeName = Field(description="Linux user that runs ROS on the robot")
    home: AbsPath = Field(description="that user's home directory")
    ros_distro: Literal["humble"] = Field("humble", description="ROS 2 distribution on the robot")
    workspace: AbsPath = Field(description="colcon workspace that holds the generated package files")
    package: PackageName = Field(
        description="ROS package (in the workspace) that installs config/ and launch/ (REP 144 name)",
    )
    ros_domain_id: DomainId = Field(
        0,
        description="ROS_DOMAIN_ID of every unit that runs ROS (0-101): nodes only see nodes of the same domain, "
        "and a unit does not read the login shell's ~/.bashrc where it is usually set",
    )
    rmw_implementation: RmwImplementation = Field(
        "rmw_fastrtps_cpp",
        description="RMW_IMPLEMENTATION of every unit that runs ROS (Humble's default: rmw_fastrtps_cpp); nodes "
        "of different DDS implementations do not reliably talk to each other",
    )


class Lidar(_Model):
    """The lidar as the hardware and its reader really behave."""

    model: Text = Field(min_length=1, description="lidar model, for comments (e.g. COIN-D6)")
    scan_topic: TopicName = Field("/scan", description="LaserScan topic slam_toolbox subscribes to")
    range_min: Meters = Field(
        ge=0, description="the reader's range_min: readings nearer are the robot's own body (self-returns)"
    )
    range_max: MetersPositive = Field(description="the farthest the hardware really reaches (m)")

    @model_validator(mode="after")
    def _check_ranges(self) -> Lidar:
        if self.range_min >= self.range_max:
            raise ValueError(
                f"range_min {self.range_min} must be below range_max {self.range_max}: nothing would be left to map"
            )
        return self


class Frames(_Model):
    """The TF frames of the chain map -> odom -> base."""

    map: FrameId = Field("map", description="fixed room frame, parent of map -> odom")
    odom: FrameId = Field("odom", description="odometry frame")
    base: FrameId = Field(description="robot base frame (the seed's robot has no base_footprint)")

    @model_validator(mode="after")
    def _check_distinct(self) -> Frames:
        names = [self.map, self.odom, self.base]
        if len(set(names)) != 3:
            raise ValueError(f"frames map/odom/base must be three different frames, got {names}")
        return self


class SlamOverride(_Model):
    """One slam_toolbox parameter changed against the stock set, with the reason written next to it."""

    value: ParamValue | None = Field(
        None, description="new value; omit for a derived parameter to keep the derived value and add a reason"
    )
    reason: Text = Field(min_length=1, pattern=r"^[^#]*$", description="why (written as `# <robot>: <reason>`)")

    @field_validator("value", mode="before")
    @classmethod
    def _check_list_items(cls, v: Any) -> Any:
        # pydantic's lax list[float] would turn [true, 0, 0] into [1.0, 0.0, 0.0]; ROS would not.
        if isinstance(v, list) and any(isinstance(x, bool | list | dict) or x is None for x in v):
            raise ValueError(f"{v!r}: a parameter list holds numbers or strings only")
        if isinstance(v, dict):
            raise ValueError("a slam_toolbox parameter value is a scalar or a list, not a mapping")
        # checked here once: inside the union every member would report its own mismatch
        for s in v if isinstance(v, list) else [v]:
            if isinstance(s, str):
                refuse_control(s)
        return v


class Slam(_Model):
    """slam_toolbox: version (the stock parameter set is the base), nodes, start order and overrides."""

    version: Literal["2.6.10"] = Field(description="slam_toolbox release on the robot; selects the stock table")
    mapping_node: Literal["async_slam_toolbox_node", "sync_slam_toolbox_node"] = Field(
        "async_slam_toolbox_node", description="node that makes a first map from scratch"
    )
    kept_map_node: Literal["map_and_localization_slam_toolbox_node", "localization_slam_toolbox_node"] = Field(
        "map_and_localization_slam_toolbox_node", description="node that runs on the kept graph"
    )
    start_order: Literal["safe", "seed"] = Field(
        "safe",
        description="safe: start without map_file_name, set_localization_mode(true), then deserialize the kept "
        "graph at the start pose. seed: map_file_name + map_start_pose at launch (the first scan becomes a "
        "permanent node before any supervisor call)",
    )
    overrides: dict[ParamName, SlamOverride] = Field(
        default_factory=dict, description="parameters changed against the stock set, each with a reason"
    )
    kept_map_parameters: dict[ParamName, SlamOverride] = Field(
        default_factory=dict,
        description="extra parameters passed only to the kept-map node in the navigation launch",
    )


class Maps(_Model):
    """The maps directory on the robot and the names of its files."""

    directory: AbsPath = Field(description="the store: kept graph, live image, original, history")
    original: SafeName = Field(description="the first map's base name (room_20260928)")
    kept: SafeName = Field("room", description="kept graph base name: <kept>.posegraph + <kept>.data")
    live: SafeName = Field("room_live", description="live image base name (localizer, keepout mask name)")
    live_formats: list[Literal["pgm", "png"]] = Field(
        default_factory=lambda: list[Literal["pgm", "png"]](["pgm"]),
        min_length=1,
        description="formats the live image is kept in",
    )
    history: int = Field(10, ge=1, le=1000, description="number of versions kept in history/")
    home_pose: SafeName = Field("home_pose.json", description="home pose file in the maps directory")
    last_pose: SafeName = Field("last_pose.json", description="last confirmed pose file in the maps directory")

    @model_validator(mode="after")
    def _check_names(self) -> Maps:
        if len({self.original, self.kept, self.live}) != 3:
            raise ValueError(
                "original, kept and live must be different names: the original must stay untouched "
                "and the live image must not overwrite the kept graph's files"
            )
        if len(set(self.live_formats)) != len(self.live_formats):
            raise ValueError("live_formats lists a format twice")
        return self


class KeepoutMaskYaml(_Model):
    """Values written into the mask's map_server YAML."""

    mode: Literal["scale", "trinary", "raw"] = Field("scale", description="map_server mode of the mask")
    negate: Annotated[Literal[0, 1], StrictChoice] = Field(0, description="0: black = occupied = keepout")
    occupied_thresh: Ratio = Field(0.65)
    free_thresh: Ratio = Field(0.25)

    @model_validator(mode="after")
    def _check_thresholds(self) -> KeepoutMaskYaml:
        if not self.free_thresh < self.occupied_thresh:
            raise ValueError(
                f"free_thresh {self.free_thresh} must be below occupied_thresh {self.occupied_thresh}: "
                "map_server would read every mask cell as occupied or free"
            )
        return self


class Keepout(_Model):
    """The room's keepout mask: how it is made and where Nav2 applies it."""

    enabled: bool = Field(True, description="serve the mask and add the filter when the mask file exists")
    # strict=False only so that a YAML list becomes the tuple; the two numbers stay strict (Meters)
    home: tuple[Meters, Meters] = Field(strict=False, description="flood-fill seed point in the map frame (home)")
    free_rule: Literal["pixel", "nav2"] = Field(
        "pixel",
        description="pixel: image value >= free_min is free (the seed); nav2: free under the map's YAML",
    )
    free_min: int = Field(250, ge=1, le=255, description="pixel value from which a cell counts as free")
    connectivity: Annotated[Literal[4, 8], StrictChoice] = Field(
        4, description="flood-fill neighbourhood (the seed used 4)"
    )
    mask: KeepoutMaskYaml = Field(default_factory=KeepoutMaskYaml)
    costmaps: list[Literal["global_costmap", "local_costmap"]] = Field(
        default_factory=lambda: list[Literal["global_costmap", "local_costmap"]](["global_costmap"]),
        description="costmaps that get the KeepoutFilter",
    )
    filter_info_topic: TopicName = Field("/costmap_filter_info")
    mask_topic: TopicName = Field("/keepout_filter_mask")

    @field_validator("filter_info_topic", "mask_topic")
    @classmethod
    def _check_absolute(cls, v: str) -> str:
        if not v.startswith("/"):
            raise ValueError(
                f"{v!r} must start with '/': in humble a relative name resolves under the costmap's "
                "namespace (/global_costmap/...) and the filter never sees the mask"
            )
        return v

    @field_validator("costmaps")
    @classmethod
    def _check_costmaps(cls, v: list[str]) -> list[str]:
        if "local_costmap" in v:
            raise ValueError(
                "keepout on the local costmap: the mask is placed by TF each update and before localization "
                "settles it lands under the robot ('Collision Ahead' on in-place turns); use global_costmap only"
            )
        if not v:
            raise ValueError("costmaps is empty: the mask would be served but never applied")
        return v


class MappingPolicy(_Model):
    """When the kept graph may grow."""

    require_confirmed_pose: bool = Field(
        True, description="map only while the scan confirms the pose (a wrong pose doubles the walls)"
    )
    require_unplugged: bool = Field(
        True, description="never map while plugged in (charger or stand: wheels turning put phantom nodes in)"
    )
    confirm_fit: Ratio = Field(0.7, description="fit score at or above which the pose counts as confirmed")
    lost_fit: Ratio = Field(0.5, description="fit score below which the pose counts as lost")

    @model_validator(mode="after")
    def _check_policy(self) -> MappingPolicy:
        if not self.require_confirmed_pose:
            raise ValueError(
                "require_confirmed_pose must be true: a graph continued from a wrong start pose got "
                "doubled walls (seed, 2026-10-02)"
            )
        if not self.require_unplugged:
            raise ValueError(
                "require_unplugged must be true: ten seconds of wheels spinning on the stand put phantom "
                "nodes into the kept graph (seed, 2026-10-06)"
            )
        if self.lost_fit > self.confirm_fit:
            raise ValueError(f"lost_fit {self.lost_fit} must not exceed confirm_fit {self.confirm_fit}")
        return self


class SaveAfterDrive(_Model):
    """Save once a drive is over: wheels were on, now off, and the robot stood long enough."""

    enabled: bool = True
    stood_s: Seconds = Field(5.0, description="seconds standing with wheels off before the save")


class GrowthGuard(_Model):
    """Thresholds that stop a bad graph from replacing the kept one."""

    min_ratio: Ratio = Field(
        0.5,
        description="refuse a graph smaller than this share of the kept one (a failed load maps from scratch)",
    )
    bytes_per_metre: Bytes = Field(262144, description="graph growth one metre of real driving can explain")
    bytes_per_radian: Bytes = Field(131072, description="graph growth one radian of real turning can explain")
    slack_bytes: Bytes = Field(1048576, description="growth always allowed (loop closures, rounding)")


class Keeping(_Model):
    """The map-keeping policy of the supervisor."""

    mapping: MappingPolicy = Field(default_factory=MappingPolicy)
    save_after_drive: SaveAfterDrive = Field(default_factory=SaveAfterDrive)
    periodic_save_s: Seconds = Field(600.0, description="save at this interval while mapping")
    growth_guard: GrowthGuard = Field(default_factory=GrowthGuard)


class Services(_Model):
    """systemd unit names on the robot (without .service)."""

    base: UnitName = Field(description="the base: driver, lidar reader, EKF")
    navigation: UnitName = Field(description="always-on navigation (slam_toolbox on the kept graph + Nav2)")
    exploration: UnitName = Field(description="exploration / remap runs")
    supervisor: UnitName = Field(description="mapkeeper supervise")
    watchdog_s: WatchdogSeconds = Field(30.0, description="WatchdogSec of the supervisor unit")
    supervisor_backend: Literal["ros2", "sim"] = Field(
        "ros2",
        description="ros2: talk to slam_toolbox over rclpy (robots); sim: the slam_toolbox 2.6.10 simulator "
        "(test robots without ROS 2)",
    )

    @model_validator(mode="after")
    def _check_distinct(self) -> Services:
        names = [self.base, self.navigation, self.exploration, self.supervisor]
        if len(set(names)) != len(names):
            raise ValueError(f"service names must be different, got {names}")
        return self


class Topics(_Model):
    """Topics the supervisor reads and writes on the robot."""

    pose: TopicName = Field("/amcl_pose", description="slam_toolbox's pose, remapped (volatile QoS)")
    initialpose: TopicName = Field("/initialpose")
    map: TopicName = Field("/map")
    driver_state: TopicName = Field(
        "/rosorin_board_driver/state", description="std_msgs/String JSON with enabled / plugged"
    )
    status: TopicName = Field("/nav/status", description="std_msgs/String JSON status record")
    cmd_vel: TopicName = Field(
        "/cmd_vel", description="velocity commands the robot's driver obeys (Nav2's velocity_smoother output)"
    )


Nav2Node = Literal[
    "controller_server",
    "local_costmap",
    "smoother_server",
    "planner_server",
    "global_costmap",
    "behavior_server",
    "bt_navigator",
    "bt_navigator_navigate_through_poses_rclcpp_node",
    "bt_navigator_navigate_to_pose_rclcpp_node",
    "waypoint_follower",
    "velocity_smoother",
]
"""The Nav2 nodes the navigation launch files start (nav2_bringup humble navigation_launch.py 43-49, 114-183),
with the costmaps (/local_costmap/local_costmap in the controller_server, /global_costmap/global_costmap in
the planner_server) and bt_navigator's two helper nodes, as nav2_bringup's params/nav2_params.yaml names them."""


class Navigation(_Model):
    """Nav2 as the navigation launch files start it: the robot's own parameters, start-up and restarts."""

    # keys and values are checked by mapkeeper.schema.nav2 at every nesting level (names, control characters,
    # rcl's types), with their own file lines; the models only know a node's parameters are a mapping
    nav2_params: dict[Nav2Node, dict[Any, Any]] = Field(
        default_factory=dict,
        description="the robot's own Nav2 parameters per node, as in its Nav2 parameter file without "
        "ros__parameters (nested keys or keys joined by '.'; `mapkeeper import --nav2 FILE` writes them). A node "
        "named here gets exactly these (plus the values render derives: frames, use_sim_time, the keepout "
        "filter); a node left out gets nav2_bringup humble's params/nav2_params.yaml block",
    )
    autostart: bool = Field(
        True, description="the lifecycle manager brings Nav2 up at launch (nav_slam.launch.py always does)"
    )
    respawn_delay_s: RespawnDelay = Field(
        2.0,
        description="seconds before ros2 launch restarts a died node (slam_toolbox, Nav2, keepout servers); "
        "nav2_bringup uses 2.0",
    )
    service_timeout_s: Seconds = Field(
        60.0, description="longest wait of explore_run.sh for one slam_toolbox service call or for the services"
    )
    explore_timeout_s: Seconds = Field(
        3600.0, description="longest exploration run; a run stopped by it is cut short and its map is not kept"
    )

    @field_validator("nav2_params", mode="before")
    @classmethod
    def _check_blocks(cls, v: Any) -> Any:
        # the values are checked against Nav2's types by mapkeeper.schema.nav2 (with file lines); here only
        # the shape: a node's parameters are a mapping, as in a parameter file
        if isinstance(v, dict):
            for node, params in v.items():
                if not isinstance(params, dict):
                    raise ValueError(f"{node}: a node's parameters are a mapping of name: value")
        return v


class RobotSpec(_Model):
    """One robot: the single source of truth for every file mapkeeper renders and every rule it enforces."""

    spec_version: Annotated[Literal[1], StrictChoice] = Field(1, description="version of this spec format")
    robot: RobotInfo
    lidar: Lidar
    frames: Frames
    slam: Slam
    maps: Maps
    keepout: Keepout
    keeping: Keeping = Field(default_factory=Keeping)
    services: Services
    topics: Topics = Field(default_factory=Topics)
    navigation: Navigation | None = Field(
        None,
        description="Nav2 (the robot's own parameters, start-up, restarts); without it Nav2 runs on nav2_bringup "
        "humble's stock parameters, with a warning",
    )

    @model_validator(mode="before")
    @classmethod
    def _check_mapping(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            raise ValueError("a robot spec is a YAML mapping with robot, lidar, frames, slam, maps, ... sections")
        return data

    _slam: ResolvedSlam | None = PrivateAttr(default=None)

    @property
    def resolved_slam(self) -> ResolvedSlam:
        """The slam_toolbox parameter set of this robot, resolved once by the loader (stock values, values
        derived from frames/lidar, overrides): what slam.yaml says and the nodes run with."""
        if self._slam is None:
            raise RuntimeError("this RobotSpec was not loaded through mapkeeper.schema.load_spec/parse_spec")
        return self._slam

    def with_resolved_slam(self, resolved: ResolvedSlam) -> RobotSpec:
        """This spec carrying ``resolved`` (the loader's last step)."""
        copy = super().model_copy()
        copy._slam = resolved
        return copy

    def model_copy(self, *, update: Mapping[str, Any] | None = None, deep: bool = False) -> RobotSpec:
        """A copy; one that changes a section the slam parameters derive from no longer carries them
        (a stale parameter set would be worse than none: load the changed spec instead)."""
        copy = super().model_copy(update=update, deep=deep)
        if update and _SLAM_INPUTS & set(update):
            copy._slam = None
        return copy


_SLAM_INPUTS = frozenset({"robot", "lidar", "frames", "slam"})
"""The sections :func:`mapkeeper.schema.resolve.resolve_slam` reads."""
