"""Site calibration: the deployment errors that a nominal site file leaves out (BS heading
offset, camera yaw and pitch against the array, GPS time lag), estimated from calibration
samples (:mod:`~meshtwin.sitecal.calibrate`) by small estimators on arrays
(:mod:`~meshtwin.sitecal.estimate`)."""

from meshtwin.sitecal.calibrate import (
    CalibrationInputError,
    SiteCalibration,
    calibrate_site,
    calibrated_site,
)

__all__ = ["CalibrationInputError", "SiteCalibration", "calibrate_site", "calibrated_site"]
