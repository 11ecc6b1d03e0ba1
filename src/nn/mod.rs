//! Our own small neural networks: dense layers, activations, MLPs, Adam, safetensors I/O.
