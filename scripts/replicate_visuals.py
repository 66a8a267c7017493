#!/usr/bin/env python3
"""Writes a copy of a URDF whose every mesh visual is there COPIES times, for measuring a robot of many triangles.

usage: replicate_visuals.py ROBOT.urdf COPIES OUT.urdf

The copies coincide (the same mesh at the same origin), so the robot looks the same while its model holds COPIES
times the triangles. Relative mesh paths are made absolute, so OUT.urdf may be written anywhere.
"""
import copy
import os
import sys
import xml.etree.ElementTree as ET


def main(argv):
    if len(argv) != 4:
        sys.stderr.write(__doc__)
        return 2
    src, out = argv[1], argv[3]
    try:
        copies = int(argv[2])
    except ValueError:
        copies = 0
    if copies < 1:
        sys.stderr.write("replicate_visuals.py: COPIES must be a whole number of at least 1, not '%s'\n" % argv[2])
        return 2
    try:
        tree = ET.parse(src)
    except (OSError, ET.ParseError) as e:
        sys.stderr.write("replicate_visuals.py: cannot read URDF '%s': %s\n" % (src, e))
        return 2
    base = os.path.dirname(os.path.abspath(src))
    meshes = 0
    for link in tree.getroot().iter("link"):
        for visual in list(link.findall("visual")):
            mesh = visual.find("geometry/mesh")
            if mesh is None:
                continue
            name = mesh.get("filename", "")
            if "://" not in name and not os.path.isabs(name):
                mesh.set("filename", os.path.join(base, name))
            meshes += 1
            index = list(link).index(visual)
            for k in range(1, copies):
                link.insert(index + k, copy.deepcopy(visual))
    if meshes == 0:
        sys.stderr.write("replicate_visuals.py: '%s' has no mesh visual to replicate\n" % src)
        return 2
    tree.write(out, xml_declaration=True, encoding="utf-8")
    print("%s: %d mesh visuals, each %d times" % (out, meshes, copies))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
