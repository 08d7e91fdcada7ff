"""The machine's camera: its view of the model, its clock, its input checks and its frames."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import simplejpeg

from excavator_arm_control.trajectory import inverse_kinematics
from excavator_camera.adapt import AdaptSettings
from excavator_camera.render import RasterRenderer, RendererError, encode_jpeg, jpeg_size, make_renderer
from excavator_camera.view import CUT, GRID, GROUND, CameraError, CameraSettings, MachineView, camera_pose
from excavator_common import codec, names, topics
from excavator_common.guards import Source
from excavator_common.values import NS, CameraModel, ImageFrame, JointSample, PathValue, PoseSample
from excavator_plant.arm_model import ArmParams, SoilParams
from excavator_plant.base_model import BaseParams
from excavator_sides.camera import CameraConfig, CameraSide

PLANT, EMULATOR = Source.fixed(names.PLANT), Source.fixed(names.NETWORK_EMULATOR)
CARRY = (0.9339, -2.1290, -0.0049)


def _view(settings: CameraSettings = CameraSettings()) -> MachineView:
    return MachineView(settings, ArmParams(), BaseParams(), SoilParams())


def test_a_point_on_the_optical_axis_is_the_image_centre():
    settings = CameraSettings()
    rot, position = camera_pose(settings, (2.0, -1.0, 0.7), BaseParams().wheel_radius_m)
    ahead = position + rot.T @ np.array([0.0, 0.0, 10.0])          # 10 m along the view
    k = settings.intrinsics
    cam = rot @ (ahead - position)
    assert (k.fx * cam[0] / cam[2] + k.cx, k.fy * cam[1] / cam[2] + k.cy) == pytest.approx((k.cx, k.cy))
    assert rot @ rot.T == pytest.approx(np.eye(3))
    # The camera looks down: a point straight ahead at its height is above the centre.
    level = position + np.array([10.0 * math.cos(0.7), 10.0 * math.sin(0.7), 0.0])
    assert (rot @ (level - position))[1] < 0.0


def test_the_bucket_below_the_ground_is_hidden_and_cuts_the_soil():
    settings = CameraSettings()
    view, renderer = _view(settings), RasterRenderer(settings)
    drag = inverse_kinematics(ArmParams(), 4.6, -1.8, -2.2)         # the dig cycle's drag: the tip 0.3 m deep
    tip = view.arm_points((0.0, 0.0, 0.0), drag)[3]
    assert tip[2] == pytest.approx(-0.3)
    rot, position = camera_pose(settings, (0.0, 0.0, 0.0), BaseParams().wheel_radius_m)
    cam = rot @ (tip - position)
    k = settings.intrinsics
    u, v = round(k.fx * cam[0] / cam[2] + k.cx), round(k.fy * cam[1] / cam[2] + k.cy)
    assert 0 <= u < settings.width_px and 0 <= v < settings.height_px       # where the tip would be seen
    around = renderer.draw(view.frame((0.0, 0.0, 0.0), drag, ()))[v - 2:v + 3, u - 2:u + 3].reshape(-1, 3).tolist()
    assert all(tuple(p) in (GROUND, GRID) for p in around), f"the submerged tip is drawn: {around}"
    view.observe((0.0, 0.0, 0.0), drag)
    view.observe((0.0, 0.0, 0.0), inverse_kinematics(ArmParams(), 4.2, -1.8, -2.3))
    assert len(view.track) == 2
    cam = rot @ ((view.track[0] + view.track[1]) / 2 - position)    # the ground between the two tip positions
    u, v = round(k.fx * cam[0] / cam[2] + k.cx), round(k.fy * cam[1] / cam[2] + k.cy)
    around = renderer.draw(view.frame((0.0, 0.0, 0.0), CARRY, ()))[v - 2:v + 3, u - 2:u + 3].reshape(-1, 3).tolist()
    assert tuple(around[12]) in (CUT, GRID) and any(tuple(p) == CUT for p in around)   # the soil it cut


def test_frames_come_on_the_clock_from_the_latest_state():
    camera = CameraSide(CameraConfig(adaptation=AdaptSettings(enabled=False)))    # a fixed camera: every instant
    camera.start(0)
    assert camera.next_tick_ns() == NS // 10
    camera.tick(NS // 10)
    assert camera.take_outputs() == [] and camera.skipped == 1          # no frame before the first pose
    camera.on_pose(150_000_000, PoseSample(140_000_000, 1.0, 0.0, 0.0, 0.2, 0.0), PLANT)
    camera.on_joints(150_000_000, JointSample(145_000_000, CARRY, (0.0, 0.0, 0.0), ()), PLANT)
    camera.tick(2 * NS // 10)
    out = dict(camera.take_outputs())
    image, model = out[topics.machine(topics.CAMERA_IMAGE)], out[topics.machine(topics.CAMERA_INFO)]
    assert isinstance(image, ImageFrame) and image.stamp_ns == 200_000_000 and image.format == "jpeg"
    assert simplejpeg.decode_jpeg(image.data).shape == (240, 320, 3) and jpeg_size(image.data) == (320, 240)
    assert model == CameraModel(200_000_000, 320, 240, *[pytest.approx(v) for v in (160 / math.tan(0.8),) * 2],
                                160.0, 120.0)
    # Late by two periods: one frame, of the latest instant; the two before it are skipped.
    camera.tick(5 * NS // 10 + 1)
    frames = [v for t, v in camera.take_outputs() if t == topics.machine(topics.CAMERA_IMAGE)]
    assert [f.stamp_ns for f in frames] == [500_000_000] and camera.skipped == 3
    assert camera.next_tick_ns() == 6 * NS // 10


def test_the_view_follows_the_arm_the_base_and_the_mission():
    view, renderer = _view(), RasterRenderer(CameraSettings())
    base = renderer.draw(view.frame((0.0, 0.0, 0.0), CARRY, ()))
    for changed in (view.frame((0.0, 0.0, 0.0), (0.3, -1.2, -1.4), ()), view.frame((1.0, 0.5, 0.3), CARRY, ()),
                    view.frame((0.0, 0.0, 0.0), CARRY, ((6.0, 1.0),))):
        assert np.abs(renderer.draw(changed).astype(int) - base).sum() > 1000


def test_bad_input_is_refused_and_changes_nothing():
    camera = CameraSide(CameraConfig())
    good = PoseSample(0, 1.0, 2.0, 0.3, 0.0, 0.0)
    camera.on_pose(0, good, PLANT)
    camera.on_pose(1, PoseSample(1, math.nan, 0.0, 0.0, 0.0, 0.0), PLANT)
    camera.on_pose(2, PoseSample(2, 5.0, 5.0, 0.0, 0.0, 0.0), Source.fixed("intruder"))
    camera.on_joints(3, JointSample(3, (0.1, 0.2), (), ()), PLANT)
    camera.on_mission(4, PathValue(4, ((math.inf, 0.0, 0.0),)), EMULATOR)
    camera.on_mission(5, PathValue(5, ((1.0, 0.0, 0.0),)), Source.fixed(names.OPERATOR_CONSOLE))
    assert camera._pose == good and camera._joints is None and camera._waypoints == ()
    assert camera.refusals.counts == {"malformed": 3, "unauthorized": 2}


@pytest.mark.parametrize("field, value, text", [
    ("rate_hz", 100.0, "rate_hz must be in (0, 60]"), ("rate_hz", 0.0, "rate_hz must be > 0"),
    ("width_px", 8, "width_px must be an integer in 16..1920"), ("jpeg_quality", 0, "jpeg_quality"),
    ("hfov_rad", 3.5, "hfov_rad"), ("pitch_rad", 2.0, "pitch_rad"), ("renderer", "opengl", "renderer must be"),
])
def test_camera_settings_out_of_range_are_refused_naming_them(field, value, text):
    with pytest.raises((CameraError, ValueError), match=text.replace("(", r"\(").replace(")", r"\)")
                       .replace("[", r"\[").replace("]", r"\]")):
        CameraSettings(**{field: value})


def test_a_renderer_that_cannot_start_says_so(monkeypatch):
    monkeypatch.setitem(sys.modules, "vtk", None)                   # as where VTK is not installed
    with pytest.raises(RendererError, match="camera renderer 'vtk' cannot start.*pip install vtk"):
        make_renderer(CameraSettings(renderer="vtk"))
    with pytest.raises(RendererError):
        CameraSide(CameraConfig(camera=CameraSettings(renderer="vtk")))


def test_frames_are_jpeg_of_the_size_and_quality_asked():
    view = _view(CameraSettings(width_px=640, height_px=480))
    image = RasterRenderer(CameraSettings(width_px=640, height_px=480)).draw(view.frame((0.0, 0.0, 0.0), CARRY, ()))
    small, large = encode_jpeg(image, 30), encode_jpeg(image, 95)
    assert jpeg_size(small) == (640, 480) and len(small) < len(large)
    for bad, reason in ((b"not a jpeg", "start-of-image"), (b"\xff\xd8" + bytes(50), "not a readable JPEG")):
        with pytest.raises(ValueError, match=reason):
            jpeg_size(bad)


def test_malformed_or_oversized_images_are_refused_by_their_receivers():
    from operator_console.web import LiveState
    topic = topics.remote(topics.CAMERA_IMAGE)
    with pytest.raises(codec.OversizedMessage):
        codec.decode(topic, codec.encode(topic, ImageFrame(0, "jpeg", bytes(topics.MAX_BYTES[topics.COMPRESSED_IMAGE]))))
    with pytest.raises(codec.MessageError, match="format 'png'"):
        codec.decode(topic, codec.encode(topic, ImageFrame(0, "png", b"\x89PNG")))
    state = LiveState()
    assert "not a JPEG" in (state.on_image(ImageFrame(5, "jpeg", b"garbage")) or "")
    assert state.image_refusals == 1 and state.freshness.stamps == {}
    good = encode_jpeg(np.zeros((24, 32, 3), dtype=np.uint8), 70)
    assert state.on_image(ImageFrame(7, "jpeg", good)) is None and state.freshness.stamps == {"camera": 7}
