"""The FMI 2.0 co-simulation slave script of the reference FMU (pythonfmu): the version-independent
slave :class:`~bayesval.vehicles.reference_fmu.slave.TruckReferenceSlave` on pythonfmu's ``Fmi2Slave``."""

from pythonfmu import Fmi2Slave

from bayesval.vehicles.fmu_export import pin_namespace
from bayesval.vehicles.reference_fmu.slave import TruckReferenceSlave

pin_namespace(globals())


class TruckReference(TruckReferenceSlave, Fmi2Slave):
    """The open tractor-semitrailer reference model (bayesval), FMI 2.0."""
