import hashlib
import os
import tempfile

import numpy as np
import trimesh

os.environ["BIDEXHD_CACHE"] = tempfile.mkdtemp()
from bidexhd.assets.convex import decompose

m = trimesh.creation.annulus(0.03, 0.05, 0.06, sections=48)
m = m.union(trimesh.creation.box((0.02, 0.08, 0.02))) if False else m
p, _ = decompose(m)
h = hashlib.sha256(b"".join(np.ascontiguousarray(x).tobytes() for x in p)).hexdigest()[:12]
print(len(p), h)
