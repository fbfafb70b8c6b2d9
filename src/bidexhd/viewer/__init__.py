"""The interactive 3D viewer (`bidexhd view`), on viser; an optional extra: pip install bidexhd[viewer]."""
