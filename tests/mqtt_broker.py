"""A local MQTT broker for the home-service tests: amqtt (pure Python) on 127.0.0.1.

    python tests/mqtt_broker.py PORT      # prints "ready" once it listens
"""

import asyncio
import sys

from amqtt.broker import Broker


async def serve(port: int) -> None:
    broker = Broker({"listeners": {"default": {"type": "tcp", "bind": f"127.0.0.1:{port}"}}})
    await broker.start()
    print("ready", flush=True)
    await asyncio.Event().wait()


if __name__ == "__main__":
    asyncio.run(serve(int(sys.argv[1])))
