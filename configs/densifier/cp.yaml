# CP-WOPT on the stacked (depth, grey) tensor.
_target_: fusionnet.densify.CPDensifier
rank: 16
iters: 150
reg: 0.01
seed: 0
