"""The kinematic twin of the world. raycast (depth images by ray casting) and primitives (the
scene's shapes as batched tensors) are self-contained: the twin's env calls them."""
