import numpy as np
import pytest

import nlpplan


@pytest.fixture(scope="session")
def kuka():
    return nlpplan.load_robot("kuka_kr600_r2830")


@pytest.fixture(scope="session")
def abb():
    return nlpplan.load_robot("abb_irb2600")


def mdh_fk_reference(mdh, q):
    """Independent numpy forward kinematics (Craig's modified DH), flange pose 4x4."""
    T = np.eye(4)
    for (a, alpha, d, offset), qi in zip(mdh, q):
        ca_, sa = np.cos(alpha), np.sin(alpha)
        th = qi + offset
        ct, st = np.cos(th), np.sin(th)
        link = np.array([[ct, -st, 0, a],
                         [st * ca_, ct * ca_, -sa, -sa * d],
                         [st * sa, ct * sa, ca_, ca_ * d],
                         [0, 0, 0, 1]])
        T = T @ link
    return T
