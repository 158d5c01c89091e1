import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_tube_cache(tmp_path_factory):
    # Tests compute their SDP tube shapes afresh (reach_tube keeps them on disk
    # between processes): a user's cache can neither help nor mislead them.
    patch = pytest.MonkeyPatch()
    patch.setenv("DRAKE_REACH_CACHE", str(tmp_path_factory.mktemp("tube_cache")))
    yield
    patch.undo()
