"""A camera's inverse response per channel, recovered from an exposure bracket of a static scene.

Methods (:data:`RESPONSE_METHODS`), one module each, each fitting one channel's samples:

- ``debevec`` (:mod:`~station.hdr.response.debevec1997`): P. Debevec and J. Malik (1997),
  "Recovering High Dynamic Range Radiance Maps from Photographs";
- ``mitsunaga`` (:mod:`~station.hdr.response.mitsunaga1999`): T. Mitsunaga and S. Nayar
  (1999), "Radiometric Self Calibration";
- ``robertson`` (:mod:`~station.hdr.response.robertson2003`): M. Robertson, S. Borman and
  R. Stevenson (2003), "Estimation-theoretic approach to dynamic range enhancement using
  multiple exposures".

Every method knows the black level (:func:`black_level`): processed images may sit on a
pedestal, and a curve fitted as if black were code 0 bends near the bottom. OpenCV's own
calibration is kept beside them as the peer (:func:`opencv_response`), and
:func:`cross_exposure_consistency` measures any response on a bracket.
"""

from station.hdr.response.consistency import cross_exposure_consistency
from station.hdr.response.curves import ChannelFit, ChannelSamples
from station.hdr.response.debevec1997 import DebevecOptions, debevec_1997
from station.hdr.response.mitsunaga1999 import MitsunagaOptions, mitsunaga_nayar_1999
from station.hdr.response.opencv_peer import OPENCV_CALIBRATORS, opencv_response
from station.hdr.response.recover import DEFAULT_METHOD, RESPONSE_METHODS, ResponseFit, recover_response
from station.hdr.response.robertson2003 import RobertsonOptions, robertson_2003
from station.hdr.response.samples import black_level, select_samples

__all__ = [
    "DEFAULT_METHOD",
    "OPENCV_CALIBRATORS",
    "RESPONSE_METHODS",
    "ChannelFit",
    "ChannelSamples",
    "DebevecOptions",
    "MitsunagaOptions",
    "ResponseFit",
    "RobertsonOptions",
    "black_level",
    "cross_exposure_consistency",
    "debevec_1997",
    "mitsunaga_nayar_1999",
    "opencv_response",
    "recover_response",
    "robertson_2003",
    "select_samples",
]
