"""The secure profile on namespaced hosts: TLS, mutual TLS, user/password, the router's access control.

Certificates and per-role configs come from deploy/make-dev-certs.sh (into the module's tmp dir);
the router runs deploy/zenoh/router-secure.json5 as rendered for them. The module makes the hosts,
the certificates, the TLS router (site "lab") and the agents once; each test runs its own probes
and session; the mutual-TLS test adds a router of its own (certificates made with --mtls).
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from netns_support import HOSTS, PY, ROOT, check_link_cut, lab_module, per_test  # noqa: F401  (fixture)

from hil.recording.reader import open_recording

pytestmark = [pytest.mark.slow, pytest.mark.netns]
PROBE = str(ROOT / "tests" / "zenoh_probe.py")
MTLS_PORT = 7449
# A probe expected to be refused gives up after this; one expected to connect keeps the project's 6 s.
REFUSED_CONNECT_TIMEOUT_MS = "2000"


def make_certs(lab, name: str, *extra: str) -> Path:
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    certs = lab.tmp / name
    subprocess.run([str(ROOT / "deploy" / "make-dev-certs.sh"), str(certs), "--san", f"IP:{lab.net.address('ops')}",
                    *extra], check=True, capture_output=True, text=True)
    return certs


@pytest.fixture(scope="module")
def secure_lab(lab_module):
    certs = lab_module.certs = make_certs(lab_module, "certs")
    lab_module.start_router(str(certs / "router.json5"), scheme="tls")
    lab_module.start_agents({h: str(certs / "agent.json5") for h in HOSTS})
    return lab_module


@pytest.fixture
def lab(secure_lab):
    yield from per_test(secure_lab)


def probe(lab, host: str, *args: str, refused: bool = False):
    """A probe process (started, not awaited): `.finish(30)` then `.output()`."""
    env = dict(os.environ, HIL_PROBE_CONNECT_TIMEOUT_MS=REFUSED_CONNECT_TIMEOUT_MS) if refused else None
    return lab.run(host, [PY, PROBE, *args], env=env)


def outputs(*procs) -> list[str]:
    for p in procs:
        p.finish(60)
    return [p.output() for p in procs]


def test_clients_without_valid_credentials_cannot_connect(lab):
    certs = lab.certs
    endpoint = lab.endpoint()
    no_login = lab.tmp / "no-login.json5"  # TLS right, no user/password
    text = (certs / "operator.json5").read_text()
    no_login.write_text(text[:text.index("    auth: { usrpwd:")] + "  },\n}\n")
    wrong = lab.tmp / "wrong-password.json5"
    wrong.write_text("\n".join(line.replace(line.split('password: "')[1].split('"')[0], "0" * 32)
                               if 'password: "' in line else line for line in text.splitlines()))
    # Only the operator role may ask agents to start or stop services: as the platform role, no agent answers.
    manifest = lab.manifest(name="acl", operator_config=str(certs / "operator.json5"))
    intruder = manifest.with_name("intruder.toml")
    intruder.write_text(manifest.read_text().replace(f'zenoh_config = "{certs / "operator.json5"}"',
                                                     f'zenoh_config = "{certs / "platform.json5"}"'))
    down_as_platform = lab.hil("ctl", "down", str(intruder))
    down_as_operator = lab.hil("ctl", "down", str(manifest))
    good, no_pw, bad_pw, nothing = outputs(  # in parallel: each refusal waits for its connect timeout
        probe(lab, "ctl", "connect", endpoint, str(certs / "operator.json5")),
        probe(lab, "ctl", "connect", endpoint, str(no_login), refused=True),
        probe(lab, "ctl", "connect", endpoint, str(wrong), refused=True),
        probe(lab, "ctl", "connect", endpoint, refused=True))  # nothing at all: no CA, no login
    assert good.startswith("connected"), good
    assert "refused" in no_pw and "refused" in bad_pw and "refused" in nothing, (no_pw, bad_pw, nothing)
    assert down_as_platform.finish(60) == 3 and "did not answer" in down_as_platform.output(), down_as_platform.output()
    # ... while the operator role gets an answer from every agent (nothing of that session runs)
    assert down_as_operator.finish(60) == 0, down_as_operator.output()
    assert down_as_operator.output().count("nothing running") == 3, down_as_operator.output()


def test_mutual_tls_router_refuses_a_client_without_its_certificate(lab):
    """A router configured for mTLS (make-dev-certs.sh --mtls): a client with its role certificate
    connects; the same config without the certificate, or with one from another CA, is refused."""
    mtls = make_certs(lab, "certs-mtls", "--mtls")
    lab.start_router(str(mtls / "router.json5"), scheme="tls", port=MTLS_PORT, site=None)
    endpoint = f"tls/{lab.net.address('ops')}:{MTLS_PORT}"
    with_cert = (mtls / "controller.json5").read_text()
    assert "enable_mtls: true" in with_cert and "connect_certificate" in with_cert
    no_cert = lab.tmp / "mtls-no-cert.json5"  # CA, user and password right; no client certificate
    no_cert.write_text("\n".join(line for line in with_cert.splitlines()
                                 if "connect_certificate" not in line and "connect_private_key" not in line))
    other_ca = lab.tmp / "mtls-other-ca.json5"  # a certificate for the role, but signed by another CA
    other_ca.write_text(with_cert.replace(f"{mtls}/controller.pem", f"{lab.certs}/controller.pem")
                        .replace(f"{mtls}/controller.key", f"{lab.certs}/controller.key"))
    assert other_ca.read_text() != with_cert
    good, missing, foreign = outputs(
        probe(lab, "ctl", "connect", endpoint, str(mtls / "controller.json5")),
        probe(lab, "ctl", "connect", endpoint, str(no_cert), refused=True),
        probe(lab, "ctl", "connect", endpoint, str(other_ca), refused=True))
    assert good.startswith("connected"), good
    assert "refused" in missing, missing
    assert "refused" in foreign, foreign


def test_only_the_controller_gets_valve_commands_applied(lab):
    """A real session under the secure profile; an authenticated platform client floods NaN valve
    commands: the router drops them (the adapter never sees one); one from the controller role reaches
    the adapter, which refuses it, so the path is live and the ACL is what stopped the others."""
    certs = lab.certs
    manifest = lab.manifest(name="secure", time_mode="real-time", duration_s=3.0,
                            # The ACL is tested here: the probe's NaN makes the adapter SAFE on purpose, and the
                            # host's timing is not the point.
                            sets=("session.fail_on_unplanned_safe=false", "session.max_missed_fraction=1.0"),
                            operator_config=str(certs / "operator.json5"),
                            service_configs={s: str(certs / f"{s}.json5")
                                             for s in ("recorder", "controller", "platform", "plant")})
    up = lab.hil("ops", "up", str(manifest))
    # Both probes connect while the session starts, and flood when told (a line on stdin).
    intruder = lab.run("ctl", [PY, PROBE, "nan-commands-on-go", lab.endpoint(), str(certs / "platform.json5"),
                               "secure", "300"], stdin=True)
    controller = lab.run("ctl", [PY, PROBE, "nan-commands-on-go", lab.endpoint(), str(certs / "controller.json5"),
                                 "secure", "1"], stdin=True)
    intruder.wait_line(r"^connected", 60)
    controller.wait_line(r"^connected", 60)
    up.wait_line(r"^armed", 90)
    intruder.send("go")
    intruder_done_ns = int(intruder.wait_line(r"^sent 300 (\d+)", 30).group(1))
    controller.send("go")
    controller.wait_line(r"^sent 1 ", 30)
    assert up.finish(90) == 0, up.output()
    assert "hil up: ended SAFE at t = " in up.output(), up.output()
    rec = open_recording(lab.tmp / "secure.mcap")
    # Every refused command is an invalid_input event of the adapter, armed or not (hil.safety.state_machine).
    refused = [e for e in rec.stream("hil/secure/events") if e.source == "plant" and e.kind == "invalid_input"]
    if ": invalid input; armed " not in up.output():  # SAFE before the refusal: only a host stall may explain it
        safe = [e for e in rec.stream("hil/secure/events") if e.source == "plant" and e.kind == "safe_entered"]
        assert safe and safe[0].detail.startswith("stale_command") and refused \
            and safe[0].header.publish_time_ns < refused[0].header.publish_time_ns, (up.output(), [e.detail for e in safe])
    assert refused, "the controller role's NaN command did not reach the adapter: the test proves nothing"
    assert all(e.header.publish_time_ns > intruder_done_ns for e in refused), [e.detail for e in refused]
    assert len(refused) == 1, [e.detail for e in refused]


def test_a_cut_tls_client_is_dropped_within_its_lease_and_gets_only_its_own_keys_back(lab):
    """Zenoh closes a TLS link under its write lock, held by a writer blocked on the cut peer's full
    socket: without the send buffer of hil.transport.config the router kept the cut client's session
    until the link returned (its token never went), and right after the reconnect samples reached the
    client under another key (41 in ~50 ms, measured; how a PlatformState once reached the adapter's
    command subscriber). With it, the lease ends the session while the link is down, as over TCP."""
    certs, name = lab.certs, "keyed"
    subscriber = lab.run("rig", [PY, PROBE, "keyed-subscriber", lab.endpoint(), str(certs / "plant.json5"), name],
                         stdin=True)
    subscriber.wait_line(r"^subscribed", 60)
    publisher = lab.run("ctl", [PY, PROBE, "keyed-publisher", lab.endpoint(), str(certs / "controller.json5"), name])
    publisher.wait_line(r"^joined ", 60)
    subscriber.wait_line(r"^receiving", 30)
    lab.net.link_down("rig")
    publisher.wait_line(r"^left ", 20)  # the router ended the cut client's session (its lease is 1 s)
    lab.net.link_up("rig")
    publisher.wait_line(r"^joined ", 30)  # reconnected by itself
    subscriber.send("report")
    report = subscriber.wait_line(r"^received (\d+) misrouted (\d+)", 30)
    assert int(report.group(1)) > 0 and int(report.group(2)) == 0, report.group(0)


def test_a_link_cut_under_the_secure_profile_loses_nothing_from_the_recording(lab):
    """The plain profile's link-cut test, under TLS + user/password + access control: the router notices
    the cut within the lease, the recorder's recovery queries and the publishers' caches are admitted
    (deploy/zenoh/router-secure.json5), and nothing reaches an input as another stream."""
    certs = lab.certs
    manifest = lab.manifest(name="securecut", time_mode="real-time", duration_s=15.0,
                            operator_config=str(certs / "operator.json5"),
                            service_configs={s: str(certs / f"{s}.json5")
                                             for s in ("recorder", "controller", "platform", "plant")})
    check_link_cut(lab, manifest, "securecut", arm_config=str(certs / "operator.json5"))
