from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture(scope="session", autouse=True)
def _private_template_cache(tmp_path_factory):
    """The CLI caches templates in the user's cache folder by default: not the tests'."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PGSE_CACHE_DIR", str(tmp_path_factory.mktemp("pgse-cache")))
        yield


@pytest.fixture(scope="session")
def shared_data():
    d = SHARED / "data"
    if not d.is_dir():
        pytest.skip(f"../shared/data not found at {d}: benchmark data tests skipped")
    return d


@pytest.fixture(scope="session")
def hand_pair():
    """Model: flat hand at spacing 0.1; data: re-triangulated (jittered, spacing 0.08) and curled."""
    from pgse_torch.synthetic import bend, ground_truth, hand

    model, rx = hand(0.1, name="model")
    d0, rz = hand(0.08, jitter=0.3, seed=1, name="data")
    data = bend(d0, rz, name="data-bent")
    return model, data, ground_truth(rz, rx)


@pytest.fixture(scope="session")
def hand_matcher(hand_pair):
    from pgse_torch import PGSEMatcher

    return PGSEMatcher.from_mesh(hand_pair[0], num_model_samples=80, num_markers=40, workers=1)
