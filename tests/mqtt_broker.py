"""A local MQTT broker for the home-service tests: amqtt (pure Python) on 127.0.0.1.

    python tests/mqtt_broker.py PORT                        # prints "ready" once it listens
    python tests/mqtt_broker.py PORT --tls DIR --password-file FILE

``--tls DIR`` serves TLS with DIR's broker.pem and broker.key (tests/data/tls);
``--password-file`` lets in only its users (``user:argon2-hash`` lines), no anonymous ones;
``--acl FILE`` restricts each user's topics with amqtt's topic-ACL plugin (a JSON file of
``{"publish": {user: [topic filters]}, "subscribe": {user: [topic filters]}}``).
"""

import argparse
import asyncio
import json
from pathlib import Path

from amqtt.broker import Broker


async def serve(port: int, tls: str | None, password_file: str | None, acl: str | None = None) -> None:
    listener = {"type": "tcp", "bind": f"127.0.0.1:{port}"}
    if tls:
        listener.update(ssl=True, certfile=str(Path(tls) / "broker.pem"), keyfile=str(Path(tls) / "broker.key"))
    config = {"listeners": {"default": listener}}
    if password_file:
        config["plugins"] = {
            "amqtt.plugins.authentication.AnonymousAuthPlugin": {"allow_anonymous": False},
            "amqtt.plugins.authentication.FileAuthPlugin": {"password_file": password_file},
        }
    if acl:
        rules = json.loads(Path(acl).read_text())
        config.setdefault("plugins", {})["amqtt.plugins.topic_checking.TopicAccessControlListPlugin"] = {
            "acl": rules["subscribe"],
            "publish_acl": rules["publish"],
        }
    broker = Broker(config)
    await broker.start()
    print("ready", flush=True)
    await asyncio.Event().wait()


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("port", type=int)
    parser.add_argument("--tls", default=None)
    parser.add_argument("--password-file", default=None)
    parser.add_argument("--acl", default=None)
    args = parser.parse_args()
    asyncio.run(serve(args.port, args.tls, args.password_file, args.acl))
