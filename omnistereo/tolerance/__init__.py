"""``omnistereo tolerance``: the study (:mod:`.study`: budget, Monte Carlo, render checks, the
result directory), its page and figures (:mod:`.page`) and calibration from renders of built
cameras (:mod:`.calibration`)."""
