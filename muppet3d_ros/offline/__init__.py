"""The node graph's stages run offline over a bag: deterministic, no DDS."""
