"""The pages and checks behind ``omnistereo calibrate --report`` and ``calibrate-rig --report``:
the calibration page (:mod:`.report`), the rig-calibration page (:mod:`.rig_report`) and the
digital-twin renders they show (:mod:`.twin`)."""
