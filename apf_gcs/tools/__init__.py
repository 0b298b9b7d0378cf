"""The commands: ``apf-gcs`` (fly, --check), ``simulate``, ``tune``, ``paper``,
``missions``; their typed options, the offline loop, logs and figures."""
