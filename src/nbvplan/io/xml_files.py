"""XML files: reading them safely, and the KML elements the writers share.

Reading goes through defusedxml with DTDs refused, so an XML bomb or an external entity in a
camera file or a segments file is one clean input error. The KML helpers build elements in
the KML 2.2 namespace for the mission maps and the GIS layers.
"""

from __future__ import annotations

import os
from xml.etree import ElementTree as ET
from xml.etree.ElementTree import Element, ParseError

import defusedxml
import defusedxml.ElementTree

from nbvplan.errors import InputError

KML_NS = "http://www.opengis.net/kml/2.2"


def read_xml_root(path: str | os.PathLike, kind: str = "XML") -> Element:
    """The root element of the XML file ``path``; InputError naming the file (``file`` when it
    cannot be read, ``xml`` when it is not usable ``kind``)."""
    source = str(path)
    try:
        return defusedxml.ElementTree.parse(os.fspath(path), forbid_dtd=True).getroot()
    except OSError as exc:
        raise InputError(source, "file", f"cannot read ({exc.strerror or exc})") from None
    except (ParseError, LookupError, defusedxml.DefusedXmlException) as exc:
        raise InputError(source, "xml", f"not usable {kind} "
                         f"({str(exc)[:80] or type(exc).__name__})") from None


def kml_tag(tag: str) -> str:
    """``tag`` in the KML namespace."""
    return f"{{{KML_NS}}}{tag}"


def kml_child(parent: ET.Element, tag: str, text: str) -> ET.Element:
    """A KML child element of ``parent`` holding ``text``."""
    element = ET.SubElement(parent, kml_tag(tag))
    element.text = text
    return element
