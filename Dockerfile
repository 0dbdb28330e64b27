# gyrodrift HTTP service: python -m app (uvicorn) with settings from GYRODRIFT_* variables.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    GYRODRIFT_HOST=0.0.0.0 \
    GYRODRIFT_PORT=8000

RUN groupadd --system --gid 10001 gyrodrift \
    && useradd --system --no-log-init --create-home --uid 10001 --gid 10001 gyrodrift
WORKDIR /srv/gyrodrift

# Dependencies in their own layer: it is rebuilt only when pyproject.toml changes.
COPY pyproject.toml ./
RUN python -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" > /tmp/requirements.txt \
    && pip install --no-cache-dir -r /tmp/requirements.txt \
    && rm /tmp/requirements.txt

COPY README.md ./
COPY core ./core
COPY api_schemas ./api_schemas
COPY app ./app
RUN pip install --no-cache-dir --no-deps .

USER 10001:10001
# matplotlib builds its font cache on first import (seconds): at build time, not on the first plot.
RUN python -c "import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot"
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('GYRODRIFT_PORT', '8000'), timeout=3)"]
CMD ["python", "-m", "app"]
