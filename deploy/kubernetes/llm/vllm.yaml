# vLLM's OpenAI-compatible server on one GPU. The model's weights are downloaded from the
# Hugging Face Hub when the pod starts (the pod needs to reach it; a gated model needs a
# token: Secret "sgnav-llm", key hf-token, optional) into an emptyDir, so a new pod
# downloads them again; mount a PersistentVolumeClaim there to keep them.
apiVersion: v1
kind: Service
metadata:
  name: sgnav-llm
  labels:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: llm
spec:
  selector:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: llm
  ports:
    - name: http
      port: 8000
      targetPort: http
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: sgnav-llm
  labels:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: llm
spec:
  replicas: 1
  # One GPU: the old pod releases it before the new one starts.
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: sgnav
      app.kubernetes.io/component: llm
  template:
    metadata:
      labels:
        app.kubernetes.io/name: sgnav
        app.kubernetes.io/component: llm
    spec:
      automountServiceAccountToken: false
      # The label NVIDIA's GPU operator (GPU feature discovery) puts on GPU nodes, and the
      # taint GPU node pools commonly carry; change both to match your cluster.
      nodeSelector:
        nvidia.com/gpu.present: "true"
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: vllm
          # Pinned: change the tag deliberately, after trying the new release.
          image: vllm/vllm-openai:v0.6.4
          args:
            - --model=Qwen/Qwen2.5-7B-Instruct
            - --served-model-name=Qwen2.5-7B-Instruct
            - --port=8000
            # sgnav's prompts and replies are short; a shorter context leaves more GPU
            # memory for concurrent requests.
            - --max-model-len=8192
          env:
            - name: HF_TOKEN
              valueFrom:
                secretKeyRef:
                  name: sgnav-llm
                  key: hf-token
                  optional: true
          ports:
            - name: http
              containerPort: 8000
          # Downloading and loading the model takes minutes.
          startupProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 10
            failureThreshold: 90
          readinessProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 10
          livenessProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 20
            failureThreshold: 3
          # A 7B model in bf16 takes about 15 GB of GPU memory: a GPU with 24 GB or more.
          resources:
            requests:
              cpu: "4"
              memory: 16Gi
            limits:
              memory: 32Gi
              nvidia.com/gpu: 1
          volumeMounts:
            - name: hf-cache
              mountPath: /root/.cache/huggingface
            # PyTorch shares tensors between processes through /dev/shm.
            - name: shm
              mountPath: /dev/shm
      volumes:
        - name: hf-cache
          emptyDir:
            sizeLimit: 40Gi
        - name: shm
          emptyDir:
            medium: Memory
            sizeLimit: 2Gi
