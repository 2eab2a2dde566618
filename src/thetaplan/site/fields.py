"""The constrained field types every part of a scenario file shares (metres, vectors, rings) and the input limits.

Input limits (docs/errors.md): larger values or settings are refused as absurd, not run into overflow.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import ConfigDict, Field

STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

MAX_METRES = 1.0e7  # |coordinate|, radius, height: 10,000 km of local metres
MAX_WEIGHT = 1.0e12
MAX_PARTICLES = 100_000
MAX_WAYPOINTS = 1_000
MAX_ITERATIONS = 10_000_000
MAX_RESTARTS = 1000
MAX_SUBDIVISIONS = 1_000
MAX_ALTITUDE_MSL = 1.0e5  # |origin.alt|, m: 100 km, far above any flight and below any overflow
MAX_NAME_BYTES = 200  # the scenario name in UTF-8: exported file names (name + suffix) stay under 255 bytes

Metres = Annotated[float, Field(ge=-MAX_METRES, le=MAX_METRES)]
Vec2 = Annotated[list[Metres], Field(min_length=2, max_length=2)]
Vec3 = Annotated[list[Metres], Field(min_length=3, max_length=3)]
Interval = Annotated[list[Metres], Field(min_length=2, max_length=2)]
PositiveFloat = Annotated[float, Field(gt=0, le=MAX_METRES)]
NonNegativeFloat = Annotated[float, Field(ge=0, le=MAX_WEIGHT)]
Latitude = Annotated[float, Field(ge=-90, le=90)]
Longitude = Annotated[float, Field(ge=-180, le=180)]
LatLon = Annotated[list[float], Field(min_length=2, max_length=2)]
Ring = Annotated[list[Vec2], Field(min_length=3)]
