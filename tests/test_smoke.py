import subprocess
import sys


def test_version():
    out = subprocess.run([sys.executable, "-m", "mrowa", "--version"], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0
    assert out.stdout.startswith("mrowa ")
