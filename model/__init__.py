"""The elasto-geometric model of a twisted pair of neo-Hookean filaments (SI units)."""
