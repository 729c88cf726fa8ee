# The base plus an LLM server: vLLM on one GPU node, serving an OpenAI-compatible API at
# http://sgnav-llm:8000/v1, and the sgnav nodes configured to use it (llm.endpoints).
# `kubectl apply -k deploy/kubernetes/llm`. The base alone needs no GPU.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: sgnav
resources:
  - ../base
  - vllm.yaml
patches:
  - path: sgnav-llm-endpoint.yaml
