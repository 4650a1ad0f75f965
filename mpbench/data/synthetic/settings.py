"""What a synthetic world is drawn from (`WorldSettings`): its sizes, shares and distributions,
every constant of `build_world`'s steps (`world`, `roads`, `junctions`) in one place."""

from __future__ import annotations

from dataclasses import dataclass, fields

#: The fields added to `WorldSettings` by issue 31, literals in `build_world` before, with the
#: values they had there. Its repr names them only where they differ from these: the repr keys
#: cached synthetic scenes and names their content (`source._parts`), so a changed value is
#: keyed, and the keys of the sets made before stay what they were.
WAS_LITERAL = {
    "draft_m": 2.0,
    "walk_spacing_m": 4.0,
    "straight_within_deg": 40.0,
    "connector_pull": 0.55,
    "connector_points": 40,
    "cycle_s": (45.0, 90.0),
    "burn_step_m": 3.0,
}


@dataclass(frozen=True, repr=False)
class WorldSettings:
    """What a world is drawn from: its sizes, shares and distributions."""

    grid: int = 6  #: intersections per side
    spacing_m: tuple[float, float] = (100.0, 170.0)  #: distance between grid lines
    jitter_m: float = 8.0  #: random shift of each intersection
    bow_share: float = 0.25  #: roads bent into a curve
    bow_m: tuple[float, float] = (3.0, 10.0)  #: lateral bow of a bent road, metres
    arterial_share: float = 0.4  #: grid lines that are arterials (the rest: local streets)
    arterial_lanes: tuple[float, float, float] = (0.0, 0.6, 0.4)  #: P(1, 2, 3 lanes each way)
    local_lanes: tuple[float, float, float] = (0.65, 0.35, 0.0)
    arterial_limit_ms: tuple[float, float] = (15.0, 20.0)  #: speed limit, drawn per road
    local_limit_ms: tuple[float, float] = (10.0, 13.0)
    lane_width_m: float = 3.5
    parking_share: float = 0.6  #: roads with parking strips on both kerbs
    parking_width_m: float = 2.4
    parking_spacing_m: float = 6.5  #: between parked-car spots
    sidewalk_m: float = 2.5  #: from the kerb (or parking strip) to a pedestrian's path
    trim_extra_m: float = 6.0  #: intersection radius beyond the widest road's half width
    sample_m: float = 1.0  #: lane point spacing
    slot_m: float = 30.0  #: spacing of the slots where moving vehicles are placed
    a_lat_ms2: float = 3.0  #: lateral acceleration that sets curve speed limits
    v_max_ms: float = 30.0
    turn_weights: tuple[float, float, float] = (0.75, 0.125, 0.125)  #: straight, left, right
    signal_share: float = 0.7  #: arterial-local intersections with signals (arterial-arterial:
    #: all); the others have stop signs on the local axis (local-local: on a random axis)
    resolution_m: float = 1.0  #: raster, metres per pixel (Argoverse 1's)
    margin_m: float = 30.0  #: raster border beyond the outermost lane
    # Below: literals in `build_world` before issue 31 (`WAS_LITERAL`).
    draft_m: float = 2.0  #: point spacing of a road's straight draft, before its bow and trim
    walk_spacing_m: float = 4.0  #: point spacing of the pedestrian paths
    straight_within_deg: float = 40.0  #: a connector turning less than this is straight on
    connector_pull: float = 0.55  #: a connector's end tangents, as a share of its chord
    connector_points: int = 40  #: a connector's curve points, before resampling at sample_m
    cycle_s: tuple[float, float] = (45.0, 90.0)  #: signal cycle, drawn per intersection
    burn_step_m: float = 3.0  #: lanes are burnt into the raster as segments this long

    def __repr__(self) -> str:
        """The dataclass repr, less the `WAS_LITERAL` fields that hold their old values."""
        shown = [
            f"{f.name}={getattr(self, f.name)!r}"
            for f in fields(self)
            if f.name not in WAS_LITERAL or getattr(self, f.name) != WAS_LITERAL[f.name]
        ]
        return f"{type(self).__qualname__}({', '.join(shown)})"


DEFAULT_WORLD = WorldSettings()
