"""Source URIs: typed parameters from constructors, one clear sentence for each mistake."""

import pytest

from station.core.errors import StationError
from station.core.uri import parse_uri
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.drivers.fake_subject import FakeSubject
from station.drivers.sources import open_camera, open_source, open_subject
from tests.conftest import SMALL_CAMERA, SMALL_SUBJECT


def test_parameters_arrive_typed():
    camera = open_camera(SMALL_CAMERA + "&bits=12&latency=3&noise=0&sun=1e5")
    assert isinstance(camera, FakeMirrorBallCamera)
    assert (camera.bits, camera.exposure_latency, camera.noise) == (12, 3, False)
    subject = open_subject(SMALL_SUBJECT + "&noise=yes")
    assert isinstance(subject, FakeSubject) and subject.noise is True


def test_open_source_picks_the_kind():
    assert isinstance(open_source(SMALL_CAMERA), FakeMirrorBallCamera)
    assert isinstance(open_source(SMALL_SUBJECT), FakeSubject)


def test_paths_keep_their_shape():
    assert parse_uri("replay://fixtures/demo?pace=1").target == "fixtures/demo"
    assert parse_uri("files:///abs/dir").target == "/abs/dir"


@pytest.mark.parametrize(
    "uri, message",
    [
        ("nothing", "is not a URI"),
        ("http://example", "is not a camera source"),
        ("fake://ball", "fake://mirrorball, not fake://ball"),
        ("fake://mirrorball?bits=x", "bits='x' is not a whole number"),
        ("fake://mirrorball?sun=nan", "sun='nan' is not a number"),
        ("fake://mirrorball?noise=maybe", "noise='maybe' is not a yes/no value"),
        ("fake://mirrorball?colour=red", "has no option 'colour'"),
        ("fake://mirrorball?bits", "malformed query"),
        ("fake://mirrorball?bits=8&bits=10", "gives 'bits' twice"),
        ("fake://mirrorball?env=moon", "unknown environment 'moon'"),
        ("fake://mirrorball?response=x", "has no option 'response'"),
        ("replay://", "names no folder"),
        ("replay://no/such/dir", "does not exist"),
        ("files://no/such/dir", "does not exist"),
    ],
)
def test_bad_camera_uris_say_what_is_wrong(uri, message):
    with pytest.raises(StationError, match=message) as caught:
        open_camera(uri)
    assert "\n" not in str(caught.value)


def test_subject_uris_are_checked_too():
    with pytest.raises(StationError, match="is not a subject source"):
        open_subject("v4l2:///dev/video0")
    with pytest.raises(StationError, match="folder somewhere does not exist"):
        open_subject("files://somewhere")
    with pytest.raises(StationError, match="fake://subject, not fake://mirrorball"):
        open_subject("fake://mirrorball")
