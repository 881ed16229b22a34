import pytest

from sarco_gui.config import DevicesConfig
from sarco_gui.devices.factory import open_devices
from sarco_gui.engine.capture import home


@pytest.fixture()
def sim_devices(request):
    """Drivers connected to a lockstep twin of the whole scanner (bean-curd phantom)."""
    phantom = getattr(request, "param", "bean-curd")
    devs = open_devices(DevicesConfig(), speed=None, phantom=phantom)
    yield devs
    devs.close()
    assert devs.world.motion.errors == [] and devs.world.force.errors == []
    assert devs.world.clock.errors == []


def homed(devs):
    home(devs)
    return devs
