# NMPC on the example plugin's plant (examples/plugin/rampc_vanderpol.py):
#   rampc --plugin examples/plugin/rampc_vanderpol.py run examples/plugin/vanderpol_nmpc.yaml
# (or `pip install -e examples/plugin` once, then `rampc run examples/plugin/vanderpol_nmpc.yaml`)
name: vanderpol_nmpc
duration: 2.0
plant:
  type: vanderpol
  x0: [1.5, 0.0]
controller:
  type: nmpc
  period: 0.1
  horizon: 1.0
  cost: {type: quadratic, Q: [1, 1], R: [0.1]}
noise: {type: none}
