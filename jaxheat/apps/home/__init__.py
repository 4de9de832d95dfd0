"""Running a controller in a home: ``jaxheat control``, an MQTT service seen by Home
Assistant, with a safety guard and a thermostat fallback (NumPy and paho-mqtt only; no JAX).

* :mod:`~jaxheat.apps.home.config`: the TOML file, validated key by key;
* :mod:`~jaxheat.apps.home.control`: the decision core (controller behind the safety guard);
* :mod:`~jaxheat.apps.home.discovery`: Home Assistant's discovery payloads;
* :mod:`~jaxheat.apps.home.service`: the MQTT service, its trace and its saved state;
* :mod:`~jaxheat.apps.home.cli`: the command, live and in replay.
"""
