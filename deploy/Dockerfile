# One image for every role of the compose file: mesh (gcf-mesh up), site router, robot.
FROM python:3.11-slim
WORKDIR /opt/gcf-mesh
COPY pyproject.toml README.md ./
COPY gcf_mesh ./gcf_mesh
COPY configs ./configs
RUN pip install --no-cache-dir . && useradd --system gcf-mesh
USER gcf-mesh
ENTRYPOINT ["gcf-mesh"]
