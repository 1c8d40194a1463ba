# Project and data locations. Override the data root with FUSIONNET_DATA=/path or paths.data_dir=...
root_dir: ${fusionnet.root:}
data_dir: ${fusionnet.data:}
output_dir: ${hydra:runtime.output_dir}
