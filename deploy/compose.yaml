# One formation across two sites: site A runs the mesh (gcf-mesh up), site B has its own
# router linked to A's and two robots that reach A only through it. Make the credentials
# first (deploy/make-secrets.sh deploy/secrets), then: docker compose -f deploy/compose.yaml up
# The run records to the "runs" volume; analyse it with gcf-mesh analyze.
name: gcf-mesh-two-sites

x-image: &image
  build: {context: .., dockerfile: deploy/Dockerfile}
  image: gcf-mesh:local

services:
  mesh:
    <<: *image
    command: [up, configs/fig12_grouped.yaml, --headless, --run, demo,
              --runs-dir, /runs, --listen, tcp/0.0.0.0:7447,
              --users, /run/secrets/robots-a, --sites, /run/secrets/sites]
    networks: [site-a, wan]
    volumes: [runs:/runs]
    secrets: [robots-a, sites]

  router-b:
    <<: *image
    command: [router, --listen, tcp/0.0.0.0:7447, --connect, tcp/mesh:7447,
              --users, /run/secrets/robots-b, --user, site-b,
              --password-file, /run/secrets/site-b-password]
    networks: [wan, site-b]
    secrets: [robots-b, site-b-password]
    depends_on: [mesh]

  robot-30:
    <<: *image
    command: [robot, --connect, tcp/router-b:7447, --run, demo, --user, robot-30,
              --password-file, /run/secrets/robot-30-password]
    networks: [site-b]
    secrets: [robot-30-password]
    depends_on: [router-b]

  robot-31:
    <<: *image
    command: [robot, --connect, tcp/router-b:7447, --run, demo, --user, robot-31,
              --password-file, /run/secrets/robot-31-password, --group, b]
    networks: [site-b]
    secrets: [robot-31-password]
    depends_on: [router-b]

networks:
  site-a: {}
  site-b: {}
  wan: {}

volumes:
  runs: {}

secrets:
  robots-a: {file: secrets/robots-a.txt}
  sites: {file: secrets/sites.txt}
  robots-b: {file: secrets/robots-b.txt}
  site-b-password: {file: secrets/site-b.password}
  robot-30-password: {file: secrets/robot-30.password}
  robot-31-password: {file: secrets/robot-31.password}
