"""The site: everything a scenario file says about the world, and nothing about planning.

- :mod:`~thetaplan.site.schema`: the scenario's fields (pydantic models), :class:`~thetaplan.site.schema.Scenario`;
- :mod:`~thetaplan.site.checks`: the cross-field rules and the wording of validation errors;
- :mod:`~thetaplan.site.load`: a scenario file read, checked and resolved to local metres;
- :mod:`~thetaplan.site.readers`: user files as text and YAML/TOML/JSON, bounded, duplicate keys refused;
- :mod:`~thetaplan.site.mapfiles`: obstacles from GeoJSON, KML and QGC geofences;
- :mod:`~thetaplan.site.terrain`: the DEM under the site;
- :mod:`~thetaplan.site.geodesy`: local metres ↔ WGS84;
- :mod:`~thetaplan.site.geometry`, :mod:`~thetaplan.site.polygons`: the obstacles' clearance geometry.
"""
