"""The mission for map viewers: KML 2.2 and GeoJSON (RFC 7946).

Both hold the waypoints (name, step, heading, pitch, altitude), the route as one line (climb
point, views, climb point) and each view's ground footprint (see
:func:`~nbvplan.io.missions.common.camera_footprint_w`) as a polygon.

Altitudes:

- KML: waypoints and route carry their altitude with ``altitudeMode`` ``absolute`` (AMSL) or
  ``relativeToGround`` (relative mode: KML has no "above take-off" mode, so a viewer draws
  them above the terrain under each point; the document's description says which); footprints
  are ``clampToGround``.
- GeoJSON: positions are (lon, lat) only. RFC 7946 reads a third coordinate as a height above
  the WGS84 ellipsoid, which neither of our modes is, so the altitude is the ``altitude_m``
  property, and ``altitude_reference`` (on the collection and on every waypoint) says which.
"""

from __future__ import annotations

import json
from xml.etree import ElementTree as ET

from nbvplan.io.missions.common import Mission, MissionWaypoint
from nbvplan.io.xml_files import KML_NS, kml_child, kml_tag


def kml_text(mission: Mission) -> str:
    """The mission as a KML document (text)."""
    ET.register_namespace("", KML_NS)
    kml = ET.Element(kml_tag("kml"))
    document = ET.SubElement(kml, kml_tag("Document"))
    kml_child(document, "name", mission.name)
    kml_child(document, "description", f"nbvplan mission; {mission.altitude_reference}")
    mode = "relativeToGround" if mission.altitude == "relative" else "absolute"

    waypoints = ET.SubElement(document, kml_tag("Folder"))
    kml_child(waypoints, "name", "waypoints")
    for waypoint in mission.waypoints:
        placemark = ET.SubElement(waypoints, kml_tag("Placemark"))
        kml_child(placemark, "name", waypoint.name)
        data = ET.SubElement(placemark, kml_tag("ExtendedData"))
        for key, value in _waypoint_properties(waypoint, mission).items():
            entry = ET.SubElement(data, kml_tag("Data"), name=key)
            kml_child(entry, "value", _kml_value(value))
        point = ET.SubElement(placemark, kml_tag("Point"))
        kml_child(point, "altitudeMode", mode)
        kml_child(point, "coordinates", _kml_position(waypoint))

    route = ET.SubElement(document, kml_tag("Placemark"))
    kml_child(route, "name", "route")
    line = ET.SubElement(route, kml_tag("LineString"))
    kml_child(line, "altitudeMode", mode)
    kml_child(line, "coordinates", " ".join(_kml_position(w) for w in mission.waypoints))

    footprints = ET.SubElement(document, kml_tag("Folder"))
    kml_child(footprints, "name", "footprints")
    for waypoint in mission.views:
        placemark = ET.SubElement(footprints, kml_tag("Placemark"))
        kml_child(placemark, "name", f"{waypoint.name} footprint")
        polygon = ET.SubElement(placemark, kml_tag("Polygon"))
        kml_child(polygon, "altitudeMode", "clampToGround")
        outer = ET.SubElement(polygon, kml_tag("outerBoundaryIs"))
        ring = ET.SubElement(outer, kml_tag("LinearRing"))
        kml_child(ring, "coordinates", " ".join(f"{lon!r},{lat!r}"
                                            for lon, lat in waypoint.footprint_lonlat.tolist()))
    return ET.tostring(kml, encoding="unicode", xml_declaration=True) + "\n"


def geojson_text(mission: Mission) -> str:
    """The mission as a GeoJSON FeatureCollection (text)."""
    features = []
    for waypoint in mission.waypoints:
        features.append(_feature({"type": "Point",
                                  "coordinates": [waypoint.lon_deg, waypoint.lat_deg]},
                                 _waypoint_properties(waypoint, mission)))
    features.append(_feature({"type": "LineString",
                              "coordinates": [[w.lon_deg, w.lat_deg] for w in mission.waypoints]},
                             {"kind": "route", "name": "route",
                              "altitudes_m": [w.altitude_m for w in mission.waypoints],
                              "altitude_reference": mission.altitude}))
    for waypoint in mission.views:
        features.append(_feature({"type": "Polygon",
                                  "coordinates": [waypoint.footprint_lonlat.tolist()]},
                                 {"kind": "footprint", "name": waypoint.name,
                                  "step": waypoint.step}))
    collection = {"type": "FeatureCollection", "name": mission.name,
                  "altitude_reference": mission.altitude,
                  "description": mission.altitude_reference, "features": features}
    return json.dumps(collection, indent=1, allow_nan=False) + "\n"


def _waypoint_properties(waypoint: MissionWaypoint, mission: Mission) -> dict:
    return {"kind": "view" if waypoint.takes_photo else "climb", "name": waypoint.name,
            "step": waypoint.step, "heading_deg": waypoint.heading_deg,
            "pitch_deg": waypoint.pitch_deg, "altitude_m": waypoint.altitude_m,
            "altitude_reference": mission.altitude, "photos": int(waypoint.takes_photo)}


def _feature(geometry: dict, properties: dict) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _kml_position(waypoint: MissionWaypoint) -> str:
    return f"{waypoint.lon_deg!r},{waypoint.lat_deg!r},{waypoint.altitude_m!r}"


def _kml_value(value: object) -> str:
    if value is None:
        return ""
    return repr(value) if isinstance(value, float) else str(value)


