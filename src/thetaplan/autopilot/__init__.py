"""Talking to a real autopilot: ArduCopter SITL fleets (:mod:`.sitl`), one MAVLink vehicle (:mod:`.link`) and the
SITL oracle that flies exported missions and compares them with what was certified (:mod:`.oracle`)."""
