# The example plugin's cost and disturbance nested in the built-in components
# (examples/plugin/rampc_vanderpol.py): a `bryson` cost in nmpc's cost:, a `pulse` gust in
# affine_state's plus:.
#   rampc --plugin examples/plugin/rampc_vanderpol.py run examples/plugin/vanderpol_bryson.yaml
name: vanderpol_bryson
duration: 2.0
plant:
  type: vanderpol
  x0: [1.5, 0.0]
controller:
  type: nmpc
  period: 0.1
  horizon: 1.0
  cost: {type: bryson, x_scale: [1, 1], u_scale: [3]}
disturbance:
  type: affine_state
  matrix: [[0, 0], [0.05, 0]]
  plus: {type: pulse, amplitude: [0, 0.5], at: 0.5, width: 0.2}
noise: {type: none}
