"""The missions shipped with apf-gcs, installed as ``apf_gcs.missions``: found by name
(``apf-gcs --mission circle``) and listed by ``apf-gcs missions``."""
