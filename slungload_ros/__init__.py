"""slungload_ros: swing-free transport of a cable-suspended load with a quadrotor."""

__version__ = '0.1.0'
