"""MuJoCo simulation of the bimanual LEAP-hand scene: scene construction, constants and rendering."""
