# sgnav on Kubernetes without a GPU: three sgnav nodes (StatefulSet) sharing one
# PostgreSQL, and HAProxy in front routing each session to one node by its id.
# Expects the namespace and two Secrets to exist first (deploy/README.md, "Secrets").
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: sgnav
labels:
  - pairs:
      app.kubernetes.io/part-of: sgnav
resources:
  - sgnav.yaml
  - proxy.yaml
  - postgres.yaml
# The generated names carry a hash of the content, so a changed sgnav.toml or haproxy.cfg
# rolls the pods that mount it.
configMapGenerator:
  - name: sgnav-config
    files:
      - sgnav.toml
  - name: sgnav-proxy-config
    files:
      - haproxy.cfg
images:
  # Set to where you pushed the image built from deploy/Dockerfile.
  - name: sgnav
    newName: sgnav
    newTag: "0.1.0"
