"""What each autopilot's firmware does with a mission, modelled from its source (docs/model.md, "Firmware"): the
parameters the model relies on (:mod:`.params`), ArduPilot's S-curve leg profile (:mod:`.scurve`) and the mission
timeline as ArduCopter flies it (:mod:`.timing`)."""
