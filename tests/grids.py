"""Small grids shared by the path, streamline and plotting tests (all 24 x 40)."""

import numpy as np

SHAPE = (24, 40)


def open_room():
    g = np.zeros(SHAPE, bool)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = True
    return g


def block_room():
    """An open room with an 8 x 8 block obstacle."""
    g = open_room()
    g[8:16, 12:20] = True
    return g


def corridor():
    """A 1-cell-wide serpentine corridor, about 120 cells long: the paper's phi underflows."""
    g = np.ones(SHAPE, bool)
    g[2, 1:39] = False
    g[2:7, 38] = False
    g[6, 1:39] = False
    g[6:11, 1] = False
    g[10, 1:39] = False
    return g
