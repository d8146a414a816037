"""The aircraft's shape and transforms for Foxglove and RViz: the plate boxes (sim_core.geometry), the
MarkerArray and TFMessage builders, an offline recording that carries them (decoded by
mcap-ros2-support, not by our own reader), a plate corner placed by the recorded transforms where
the simulation puts it, and the shipped Foxglove layout (fresh, every topic in the contract)."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import require

from sim_core import build_model, load_config
from sim_core import layout as L
from sim_core.dynamics import body_states
from sim_core.evaluation import limit_bounds
from sim_core.geometry import box_corners, hinge_lines, plate_boxes
from sim_core.interface import contract as C
from sim_core.interface import messages as M

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import foxglove_layout  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return build_model(load_config())


def _R(q) -> np.ndarray:
    return M.quat_to_matrix(np.array([q], float))[0]


def test_plate_boxes_are_the_models_plates(model):
    g = model.config.geometry
    boxes = {b.name: b for b in plate_boxes(model)}
    assert set(boxes) == set(model.plate_names)
    centre = boxes["centre_wing"]
    assert centre.body == "A"
    assert centre.size == pytest.approx((g.chord_m, g.span_centre_m, g.plate_thickness_m))
    assert centre.orientation == pytest.approx((1.0, 0.0, 0.0, 0.0))
    assert boxes["right_wing"].body == "B" and boxes["left_wing"].body == "C"
    assert boxes["right_wing"].size[1] == pytest.approx(g.span_outer_m)
    for name, row in zip(model.plate_names, model.plates, strict=True):
        b = boxes[name]
        R = _R(b.orientation)  # the box's axes are the plate's chordwise, spanwise, normal axes
        for k, col in enumerate((L.PL_X, L.PL_Y, L.PL_Z)):
            assert R[:, k] == pytest.approx(row[col : col + 3], abs=1e-12), (name, k)
        assert b.size[0] * b.size[1] == pytest.approx(row[L.PL_AREA])
    # the vertical tail stands in A's X-Z plane: its span along -Z (up), its normal along Y
    vt = _R(boxes["vertical_tail"].orientation)
    assert vt[:, 1] == pytest.approx([0, 0, -1], abs=1e-12)
    assert vt[:, 2] == pytest.approx([0, 1, 0], abs=1e-12)


def test_marker_array(model):
    boxes = plate_boxes(model)
    d = M.geometry_markers(boxes, hinge_lines(model), 0.0)
    cubes = [m for m in d["markers"] if m["type"] == M.MARKER_CUBE]
    assert len(cubes) == len(boxes)
    ids = [(m["ns"], m["id"]) for m in cubes]
    assert len(set(ids)) == len(ids)  # unique (namespace, id)
    assert ids == [("A", 0), ("B", 0), ("C", 0), ("A", 1), ("A", 2)]  # the model's plate order
    for m, b in zip(cubes, boxes, strict=True):
        assert m["header"]["frame_id"] == m["ns"] == b.body
        assert m["frame_locked"] is True and m["action"] == M.MARKER_ADD
        assert [m["scale"][k] for k in "xyz"] == list(b.size)
        assert [m["pose"]["position"][k] for k in "xyz"] == list(b.center)
        assert [m["pose"]["orientation"][k] for k in "wxyz"] == list(b.orientation)
        assert tuple(m["color"][k] for k in "rgba") == M.BODY_COLOURS[b.body]
        assert m["text"] == b.name
    (line,) = [m for m in d["markers"] if m["type"] == M.MARKER_LINE_LIST]
    assert line["header"]["frame_id"] == "A" and line["ns"] == M.HINGE_NAMESPACE
    assert len(line["points"]) == 4  # two segments, one per hinge
    p0, u0 = model.hinge(0)
    start = [line["points"][0][k] for k in "xyz"]
    assert start == pytest.approx(p0 + M.HINGE_DRAWN_M[0] * u0)
    # a second build gives the same ids (a display replaces, never duplicates)
    assert M.geometry_markers(boxes, hinge_lines(model)) == M.geometry_markers(
        boxes, hinge_lines(model)
    )


def test_static_transforms_are_the_documented_axes():
    tf = {t["child_frame_id"]: t for t in M.tf_static()["transforms"]}
    world = tf[C.FRAME_INERTIAL]
    assert world["header"]["frame_id"] == C.FRAME_WORLD
    R = _R([world["transform"]["rotation"][k] for k in "wxyz"])
    # deploy_inertial's axes in map (X east, Y north, Z up): X0 down, Y0 east, Z0 south
    assert R[:, 0] == pytest.approx([0, 0, -1], abs=1e-15)
    assert R[:, 1] == pytest.approx([1, 0, 0], abs=1e-15)
    assert R[:, 2] == pytest.approx([0, -1, 0], abs=1e-15)
    base = tf[C.FRAME_BASE_LINK]
    assert base["header"]["frame_id"] == C.BODY_FRAMES[0]
    Rb = _R([base["transform"]["rotation"][k] for k in "wxyz"])
    assert np.diag(Rb) == pytest.approx(C.FRD_TO_FLU, abs=1e-15)  # FLU from FRD, as the sensors


def test_body_transforms_are_the_odometry_poses():
    from test_interface import SAMPLE, T

    tf = M.tf_bodies(SAMPLE, T)["transforms"]
    assert [t["child_frame_id"] for t in tf] == list(C.BODY_FRAMES)
    for i, t in enumerate(tf):
        odom = M.odometry(SAMPLE, i, T)
        assert t["header"] == odom["header"]  # same parent frame and stamp
        assert t["transform"]["translation"] == odom["pose"]["pose"]["position"]
        assert t["transform"]["rotation"] == odom["pose"]["pose"]["orientation"]


# ---- the offline recording -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def offline(tmp_path_factory):
    require("mcap_ros2")
    from sim_core.recording import write_mcap
    from sim_core.simulation import simulate

    result = simulate(load_config())
    path = tmp_path_factory.mktemp("fox") / "run.mcap"
    write_mcap(result, path)
    return result, path


def decoded_messages(path) -> dict[str, list]:
    """topic -> [(log time ns, decoded message)] with mcap-ros2-support's decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        r = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _s, ch, msg, ros in r.iter_decoded_messages():
            out.setdefault(ch.topic, []).append((msg.log_time, ros))
    return out


def test_offline_recording_carries_geometry_and_transforms(offline):
    _, path = offline
    msgs = decoded_messages(path)
    assert len(msgs[C.GEOMETRY]) == 1 and len(msgs[C.TF_STATIC]) == 1
    assert len(msgs[C.TF]) == len(msgs[C.CLOCK]) == 601  # one per sample
    markers = msgs[C.GEOMETRY][0][1].markers
    assert [m.header.frame_id for m in markers[:5]] == ["A", "B", "C", "A", "A"]
    for (log_tf, tf), (log_odom, odom) in zip(msgs[C.TF], msgs[C.ODOM["A"]], strict=True):
        assert log_tf == log_odom
        st, so = tf.transforms[0].header.stamp, odom.header.stamp
        assert (st.sec, st.nanosec) == (so.sec, so.nanosec)  # the sample's sim time
        assert st.sec * 1_000_000_000 + st.nanosec == log_tf  # = its log time here
        assert [t.child_frame_id for t in tf.transforms] == list(C.BODY_FRAMES)
    with open(path, "rb") as fh:
        from mcap.reader import make_reader

        s = make_reader(fh).get_summary()
    for ch in s.channels.values():
        assert s.schemas[ch.schema_id].name == C.TOPIC_TYPES[ch.topic]


def _tf_matrix(t) -> np.ndarray:
    """4x4 of a decoded geometry_msgs/Transform (or Pose)."""
    tr = getattr(t, "translation", None) or t.position
    q = getattr(t, "rotation", None) or t.orientation
    T = np.eye(4)
    T[:3, :3] = _R([q.w, q.x, q.y, q.z])
    T[:3, 3] = [tr.x, tr.y, tr.z]
    return T


def plate_corner_from_recording(msgs: dict, k: int, plate: int, corner: np.ndarray) -> np.ndarray:
    """A plate's box corner (offset in the box's own axes, m) in FRAME_WORLD at the k-th /tf
    message: /tf_static (world <- inertial) * /tf (inertial <- body) * marker pose (body <- box)."""
    static = {t.child_frame_id: t for t in msgs[C.TF_STATIC][0][1].transforms}
    marker = msgs[C.GEOMETRY][0][1].markers[plate]
    body = {t.child_frame_id: t for t in msgs[C.TF][k][1].transforms}[marker.header.frame_id]
    assert body.header.frame_id == static[C.FRAME_INERTIAL].child_frame_id
    assert static[C.FRAME_INERTIAL].header.frame_id == C.FRAME_WORLD
    T = (
        _tf_matrix(static[C.FRAME_INERTIAL].transform)
        @ _tf_matrix(body.transform)
        @ _tf_matrix(marker.pose)
    )
    return (T @ np.append(corner, 1.0))[:3]


def plate_corner_from_model(model, y: np.ndarray, plate: int, signs) -> np.ndarray:
    """The same corner from the model's arrays and a state: the plate's reference point and axes
    (layout.PL_*), the body's pose (dynamics.body_states), and map = (east, north, up) =
    (Y0, -Z0, -X0) written out."""
    row = model.plates[plate]
    chord = row[L.PL_CHORD]
    half = np.array([chord, row[L.PL_AREA] / chord, model.config.geometry.plate_thickness_m]) / 2
    local = row[L.PL_REF : L.PL_REF + 3] + sum(
        s * h * row[a : a + 3]
        for s, h, a in zip(signs, half, (L.PL_X, L.PL_Y, L.PL_Z), strict=True)
    )
    bs = np.empty((3, 13))
    body_states(y, model.P, bs)
    i = int(row[L.PL_BODY])
    p_inertial = bs[i, 0:3] + _R(bs[i, 6:10]) @ local
    x0, y0, z0 = p_inertial
    return np.array([y0, -z0, -x0])


@pytest.mark.parametrize("t_sample", [0.0, 1.1, 2.0])  # folded; right wing swinging; deployed
def test_recorded_transforms_put_a_plate_corner_where_the_model_says(offline, t_sample):
    result, path = offline
    msgs = decoded_messages(path)
    t, y, _ = result.resample(result.config.output.dt_s)
    k = int(np.argmin(np.abs(t - t_sample)))
    signs = (1, -1, 1)  # leading edge, left end, lower face of the box
    for plate in range(len(result.model.plate_names)):
        marker = msgs[C.GEOMETRY][0][1].markers[plate]
        half = np.array([marker.scale.x, marker.scale.y, marker.scale.z]) / 2
        got = plate_corner_from_recording(msgs, k, plate, np.array(signs) * half)
        want = plate_corner_from_model(result.model, y[k], plate, signs)
        assert got == pytest.approx(want, abs=1e-9), (plate, t_sample)
    # and sim_core.geometry.box_corners agrees with the marker's own corners in its body frame
    box = plate_boxes(result.model)[1]
    c = box_corners(box)
    assert np.ptp(c, axis=0) == pytest.approx(np.abs(_R(box.orientation)) @ np.array(box.size))


# ---- the layout --------------------------------------------------------------------------------------
def test_the_shipped_layout_is_fresh():
    assert foxglove_layout.LAYOUT_PATH.read_text() == foxglove_layout.render()  # else --write
    assert foxglove_layout.main(["--check"]) == 0


def test_every_topic_of_the_layout_is_in_the_contract():
    d = json.loads(foxglove_layout.LAYOUT_PATH.read_text())
    topics = foxglove_layout.referenced_topics(d)
    assert {C.GEOMETRY, C.LOADS, C.EVENTS} <= topics
    assert topics <= set(C.TOPIC_TYPES)
    # panel ids are Type!name and every leaf of the layout tree is a configured panel
    leaves: list[str] = []

    def walk(node):
        if isinstance(node, str):
            leaves.append(node)
        else:
            walk(node["first"])
            walk(node["second"])

    walk(d["layout"])
    assert sorted(leaves) == sorted(d["configById"])
    assert all("!" in p for p in leaves)
    assert d["configById"]["3D!aircraft"]["followTf"] == C.BODY_FRAMES[0]


def test_layout_plots_the_evaluated_channels_with_their_limits():
    d = json.loads(foxglove_layout.LAYOUT_PATH.read_text())
    bounds = limit_bounds(load_config().limits)
    for panel, channel, item in [
        ("Plot!load_factor", "load_factor", "load_factor"),
        ("Plot!hinge_moment", "hinge_moment", "hinge_moment"),
        ("Plot!wing_bending", "M_bending", "wing_bending"),
    ]:
        paths = d["configById"][panel]["paths"]
        assert paths[0]["value"] == f"{C.LOADS}.position[{C.LOAD_NAMES.index(channel)}]"
        lines = sorted(float(p["value"]) for p in paths[1:])
        assert lines == sorted(v for v in bounds[item] if v is not None), panel
