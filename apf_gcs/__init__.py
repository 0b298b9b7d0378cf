"""apf-gcs: a MAVLink companion controller that makes a quadcopter follow a
moving target with the artificial-potential-field law of Kownacki (Sensors
2024, 24, 1343)."""

__version__ = "0.1.0"
