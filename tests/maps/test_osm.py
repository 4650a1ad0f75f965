"""OpenStreetMap road graphs as drivable areas: graphs written in code, and the real ones."""

from __future__ import annotations

import json
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from networkx.readwrite import json_graph

from mpbench.core.errors import DataError
from mpbench.maps.osm import list_osm_graphs, load_osm_map, road_centerlines, road_segments

NAVMAP = Path(__file__).resolve().parents[2].parent / "shared/data/osm/argoverse-navmap"


def write_graph(
    path: Path,
    edges: list[tuple[tuple[float, float], tuple[float, float]]],
    one_way: bool = False,
) -> Path:
    """A directed road graph in networkx's adjacency JSON, both directions of each road (only
    the given one if `one_way`)."""
    g = nx.DiGraph()
    ids: dict[tuple[float, float], int] = {}
    for a, b in edges:
        for p in (a, b):
            if p not in ids:
                ids[p] = len(ids)
                g.add_node(ids[p], x=p[0], y=p[1])
        g.add_edge(ids[a], ids[b])
        if not one_way:
            g.add_edge(ids[b], ids[a])
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_graph.adjacency_data(g)))
    return path


@pytest.fixture
def cross(tmp_path) -> Path:
    """Two 200 m roads crossing at (1000, 2000): a city 'PIT'."""
    return write_graph(
        tmp_path / "maps" / "PIT.json",
        [
            ((900.0, 2000.0), (1000.0, 2000.0)),
            ((1000.0, 2000.0), (1100.0, 2000.0)),
            ((1000.0, 1900.0), (1000.0, 2000.0)),
            ((1000.0, 2000.0), (1000.0, 2100.0)),
        ],
    )


def test_each_road_once(cross):
    segs = road_segments(cross)
    assert segs.shape == (4, 2, 2)  # 8 directed edges, 4 roads


@pytest.mark.parametrize("hw", [2.0, 5.0])
def test_buffered_roads(cross, hw):
    m = load_osm_map(cross, half_width=hw)
    assert m.city == "PIT" and f"half-width {hw:g} m" in m.source
    on = np.array([[950.0, 2000.0], [1000.0, 1950.0], [1050.0, 2000.0 + 0.9 * hw]])
    off = np.array([[950.0, 2000.0 + 1.1 * hw + m.resolution], [1050.0, 1950.0], [0.0, 0.0]])
    assert m.contains(on).all() and not m.contains(off).any()
    # the area of a plus of two 200 m roads: 2 * (2 hw * 200) - (2 hw)^2 + the rounded ends
    area = m.raster.sum() * m.resolution**2
    expected = 2 * (2 * hw * 200) - (2 * hw) ** 2 + np.pi * hw**2
    assert area == pytest.approx(expected, rel=0.03)


def _ends(lines) -> set:
    return {(tuple(c[0]), tuple(c[-1])) for c in lines}


def test_centre_lines_run_junction_to_junction_each_way(cross):
    lines = road_centerlines(cross)
    # 4 arms into the crossing and 4 out of it: a line each, in its direction of travel
    assert len(lines) == 8 and all(len(c) == 2 for c in lines)
    centre = (1000.0, 2000.0)
    assert _ends(lines) >= {((900.0, 2000.0), centre), (centre, (900.0, 2000.0))}
    kept = load_osm_map(cross, 3.0).centerlines
    assert [c.tolist() for c in kept] == [c.tolist() for c in lines]


def test_centre_lines_chain_through_nodes_where_the_road_goes_on(tmp_path):
    # a two-way road of three edges bending at its middle nodes, and a one-way spur
    road = [((0.0, 0.0), (50.0, 0.0)), ((50.0, 0.0), (100.0, 10.0)), ((100.0, 10.0), (150.0, 10.0))]
    path = write_graph(tmp_path / "PIT.json", road)
    lines = road_centerlines(path)
    assert len(lines) == 2 and all(len(c) == 4 for c in lines)
    assert _ends(lines) == {((0.0, 0.0), (150.0, 10.0)), ((150.0, 10.0), (0.0, 0.0))}
    one = road_centerlines(write_graph(tmp_path / "one" / "PIT.json", road, one_way=True))
    assert [c.tolist() for c in one] == [[[0, 0], [50, 0], [100, 10], [150, 10]]]


def test_a_loop_without_junctions_is_one_line(tmp_path):
    square = [((0.0, 0.0), (10.0, 0.0)), ((10.0, 0.0), (10.0, 10.0)), ((10.0, 10.0), (0.0, 0.0))]
    lines = road_centerlines(write_graph(tmp_path / "PIT.json", square, one_way=True))
    assert len(lines) == 1 and len(lines[0]) == 4 and (lines[0][0] == lines[0][-1]).all()


def test_folder_listing(cross):
    assert list_osm_graphs(cross.parent.parent) == [cross]
    assert list_osm_graphs(cross.parent) == [cross]


@pytest.mark.parametrize("hw", [0.0, -3.0, float("nan")])
def test_bad_width(cross, hw):
    with pytest.raises(DataError) as e:
        load_osm_map(cross, half_width=hw)
    assert e.value.kind == "bad road width" and "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("{", "corrupt map"),
        ("[1, 2]", "corrupt map"),
        ('{"nodes": [], "adjacency": []}', "empty map"),
        (
            '{"directed": true, "multigraph": false, "graph": [], "nodes": [{"id": 0}], '
            '"adjacency": [[]]}',
            "corrupt map",
        ),
    ],
)
def test_bad_graph(tmp_path, text, kind):
    path = tmp_path / "PIT.json"
    path.write_text(text)
    with pytest.raises(DataError) as e:
        load_osm_map(path)
    assert e.value.kind == kind and str(e.value).startswith(str(path)) and "\n" not in str(e.value)


def test_missing_folder(tmp_path):
    with pytest.raises(DataError) as e:
        list_osm_graphs(tmp_path / "nope")
    assert e.value.kind == "not found"
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError) as e:
        list_osm_graphs(tmp_path / "empty")
    assert e.value.kind == "no map files"


@pytest.mark.shared
def test_real_graphs_in_city_frames():
    if not NAVMAP.exists():
        pytest.skip(f"the OpenStreetMap navigation maps are not at {NAVMAP}")
    files = list_osm_graphs(NAVMAP)
    assert [f.stem for f in files] == ["MIA", "PIT"]
    pit = road_segments(files[1]).reshape(-1, 2)
    # the Argoverse 1 PIT sample's tracks lie in x 1,809..4,770, y 416..2,640 (data/SOURCES.md)
    assert pit[:, 0].min() < 1809 and pit[:, 0].max() > 4770
    assert pit[:, 1].min() < 416 and pit[:, 1].max() > 2640
    lines = road_centerlines(files[1])
    # every directed edge lies on exactly one line
    edges = sum(len(c) - 1 for c in lines)
    graph = json_graph.adjacency_graph(json.loads(files[1].read_text()))
    assert edges == sum(1 for u, v in graph.edges() if u != v)
