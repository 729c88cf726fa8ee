# `kubectl apply -k deploy/kubernetes`: the base (three sgnav nodes, the proxy, a reference
# PostgreSQL). `kubectl apply -k deploy/kubernetes/llm` applies the base with a vLLM server
# on a GPU node. See deploy/README.md.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - base
