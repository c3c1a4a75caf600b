"""The FMI 3.0 co-simulation slave script of the reference FMU (pythonfmu3): the version-independent
slave :class:`~bayesval.vehicles.reference_fmu.slave.TruckReferenceSlave` on pythonfmu3's ``Fmi3Slave``."""

from pythonfmu3 import Fmi3Slave

from bayesval.vehicles.reference_fmu.slave import TruckReferenceSlave


class TruckReference(TruckReferenceSlave, Fmi3Slave):
    """The open tractor-semitrailer reference model (bayesval), FMI 3.0."""
