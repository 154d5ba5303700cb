"""The car as equations: the symbolic model from energy (CasADi), signal identities, the load
model, numeric plants at a load, actuators, sensors, exact discretisation, the load-affine form.
"""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "signals": ['Signal', 'signal', 'SIGNALS', 'at_shoe', 'SHOE_KINDS'],
    "car_model": ['SHOES', 'AXES', 'COORDINATES', 'PARAMETER_NAMES', 'RAIL_INPUTS', 'FORCE_INPUTS',
                  'OUTPUT_NAMES', 'STATE_NAMES', 'QUASI_STATIC_STATE_NAMES', 'RotationSigns',
                  'CarModel', 'build_car_model', 'per_shoe_parameter'],
    "lagrange": ['EnergySystem', 'SecondOrderMatrices', 'SymbolicStateSpace', 'second_order_matrices',
                 'symbolic_state_space', 'quasi_static_state_space'],
    "load_model": ['MassProperties', 'mass_properties'],
    "plant": ['Plant', 'car_parameters', 'build_plant', 'build_plants', 'uniform_shoe_parameters',
              'require_inertial_rollers'],
    "actuator": ['ActuatorModel', 'actuated_plant'],
    "sensors": ['SensorModel'],
    "discretize": ['DiscreteSystem', 'discretize_zoh'],
    "descriptor": ['LoadDescriptor', 'load_descriptor'],
})
