"""Writes face_mesh_connections.json (edge lists of MediaPipe's face mesh, used to draw the
landmark overlay) from mediapipe/python/solutions/face_mesh_connections.py in the PyPI wheel
mediapipe==0.10.14 (Apache-2.0). The module only defines frozensets of index pairs; it is read
from the wheel and executed in isolation, without installing mediapipe.

Usage: python assets/models/extract_connections.py path/to/mediapipe-0.10.14-*.whl
"""
import json
import pathlib
import sys
import zipfile

wheel = zipfile.ZipFile(sys.argv[1])
source = wheel.read("mediapipe/python/solutions/face_mesh_connections.py").decode()
names = {}
exec(compile(source, "face_mesh_connections.py", "exec"), names)
groups = ["TESSELATION", "LIPS", "LEFT_EYE", "RIGHT_EYE", "LEFT_EYEBROW", "RIGHT_EYEBROW",
          "FACE_OVAL", "NOSE", "LEFT_IRIS", "RIGHT_IRIS"]
out = {g.lower(): sorted([list(e) for e in names["FACEMESH_" + g]]) for g in groups}
path = pathlib.Path(__file__).with_name("face_mesh_connections.json")
path.write_text(json.dumps(out, separators=(",", ":")) + "\n")
print({k: len(v) for k, v in out.items()})
